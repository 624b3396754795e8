"""What ``offline`` and ``batch`` write (``--outputs``): the Parquet tables, the output bag, or
the bag with only some of its topics.

A spec is a comma-separated list, the option repeatable: ``tables``, ``bag`` (every topic
offline writes) and ``bag:TOPIC,TOPIC...`` (those topics only; a topic begins with ``/``, so the
commas after ``bag:`` that precede a ``/`` continue its list). ``tables,bag:/friction/estimate``
writes both. The cores run the same whatever is written.
"""
from __future__ import annotations

from dataclasses import dataclass

# every topic offline can write, in the order it writes them
BAG_TOPICS = ('/friction/tyre', '/road/classification', '/road/particles', '/friction/estimate',
              '/road/classification_smoothed', '/road/classification_retrospective', '/ground_truth/road',
              '/friction/road_type_evidence')


@dataclass(frozen=True)
class OutputSpec:
    tables: bool = False
    bag_topics: frozenset = frozenset()     # empty: no bag

    @property
    def bag(self) -> bool:
        return bool(self.bag_topics)

    def writes(self, topic: str) -> bool:
        return topic in self.bag_topics

    @property
    def text(self) -> str:
        """The spec as ``--outputs`` takes it (canonical order), for summaries and digests."""
        parts = ['tables'] if self.tables else []
        if self.bag_topics == frozenset(BAG_TOPICS):
            parts.append('bag')
        elif self.bag_topics:
            parts.append('bag:' + ','.join(t for t in BAG_TOPICS if t in self.bag_topics))
        return ','.join(parts)


def parse_outputs(texts: list[str] | str) -> OutputSpec:
    """``--outputs`` values -> OutputSpec; ValueError (one line) for an unknown output or topic."""
    if isinstance(texts, str):
        texts = [texts]
    tables, topics, in_bag_list = False, set(), False
    for token in (t.strip() for text in texts for t in text.split(',')):
        if not token:
            raise ValueError('--outputs: an empty item (write e.g. tables,bag)')
        if token.startswith('/') and in_bag_list:
            name = token
        elif token == 'tables':
            tables, in_bag_list = True, False
            continue
        elif token == 'bag':
            topics.update(BAG_TOPICS)
            in_bag_list = False
            continue
        elif token.startswith('bag:'):
            name, in_bag_list = token[4:], True
        else:
            raise ValueError(f'--outputs: unknown output {token!r} (choose tables, bag or bag:TOPIC,...)')
        if name not in BAG_TOPICS:
            raise ValueError(f'--outputs: offline writes no topic {name!r} (it writes {", ".join(BAG_TOPICS)})')
        topics.add(name)
    if not tables and not topics:
        raise ValueError('--outputs: nothing to write')
    return OutputSpec(tables, frozenset(topics))


class NoBag:
    """Stands in for :class:`friction_io.bag.BagWriter` when no bag is written."""
    counts: dict = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def write(self, *args, **kwargs) -> None:
        pass

    def write_raw(self, *args, **kwargs) -> None:
        pass


class TopicFilter:
    """A BagWriter that writes only the ``topics`` of a spec (the others are dropped unconverted)."""

    def __init__(self, writer, topics: frozenset):
        self.writer, self.topics = writer, topics

    @property
    def counts(self) -> dict:
        return self.writer.counts

    def __enter__(self):
        self.writer.__enter__()
        return self

    def __exit__(self, *exc):
        return self.writer.__exit__(*exc)

    def write(self, topic, *args, **kwargs) -> None:
        if topic in self.topics:
            self.writer.write(topic, *args, **kwargs)

    def write_raw(self, topic, *args, **kwargs) -> None:
        if topic in self.topics:
            self.writer.write_raw(topic, *args, **kwargs)
