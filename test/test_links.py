"""friction_io.links: the check replay uses to start only on a graph connected end to end."""
from friction_io.links import PUBLISHERS, SUBSCRIBERS, unmatched_links

GRAPH_SUBSCRIBERS = {'/road/classification': 2, '/road/particles': 1, '/road/classification_smoothed': 0}
GRAPH_PUBLISHERS = {'/road/surface': 1}


def check(values):
    return unmatched_links(values, lambda t: GRAPH_SUBSCRIBERS.get(t, 0), lambda t: GRAPH_PUBLISHERS.get(t, 0))


def test_a_node_matched_with_every_peer_the_graph_shows_is_connected():
    values = {SUBSCRIBERS + '/road/classification': '2', SUBSCRIBERS + '/road/particles': '1',
              SUBSCRIBERS + '/road/classification_smoothed': '0', PUBLISHERS + '/road/surface': '1',
              'inputs': '12', 'effective_sample_size': '87.5'}
    assert check(values) == []


def test_each_link_short_of_the_graph_is_named_with_its_counts():
    values = {SUBSCRIBERS + '/road/classification': '1', SUBSCRIBERS + '/road/particles': '0',
              PUBLISHERS + '/road/surface': '0'}
    assert check(values) == ['/road/classification (matched 1 of 2 subscribers)',
                             '/road/particles (matched 0 of 1 subscribers)',
                             '/road/surface (matched 0 of 1 publishers)']


def test_more_matches_than_the_observer_sees_yet_is_not_a_gap_and_junk_is_ignored():
    # the observer's own view of the graph may lag the node's: extra matches are fine
    values = {SUBSCRIBERS + '/road/particles': '3', PUBLISHERS + '/road/surface': 'n/a'}
    assert check(values) == []


def test_a_foreign_key_naming_no_valid_topic_is_skipped():
    def strict(topic):
        if not topic.startswith('/') or ' ' in topic or '//' in topic:
            raise ValueError(f'invalid topic {topic!r}')
        return 1
    values = {PUBLISHERS: '0', PUBLISHERS + 'a b': '0', PUBLISHERS + '/a//b': '0',
              PUBLISHERS + '/road/surface': '0'}
    assert unmatched_links(values, strict, strict) == ['/road/surface (matched 0 of 1 publishers)']


def test_reports_name_their_node():
    from friction_io.links import NODE_KEY, reporter_id
    values = {NODE_KEY: '/car1/classifier_node', PUBLISHERS + '/road/surface': '1',
              SUBSCRIBERS + '/road/particles': '1'}
    assert reporter_id('road_classifier: classifier_node', values) == '/car1/classifier_node'
    assert reporter_id('other: status', {'level': 'ok'}) == 'other: status'
