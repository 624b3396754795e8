"""The estimator core over a drive's chassis samples in a process of its own (``offline --jobs 2``).

The estimator reads nothing of the classifier or the fusion: its outputs are a function of the
chassis samples alone, in their order. ``offline`` can therefore run it ahead in a forked child
over the chassis samples it has read, while the parent runs the classifier and the fusion. The
child sends each sample's outputs back in the input's order, in chunks of ``chunk`` samples, and
the parent takes them one sample at a time where it would have called ``estimator.process``:
the same outputs in the same order, the work split over two cores.

A sample the estimator refuses (``ValueError``, a counted rejection in ``offline``) comes back
as ``None``. Any other exception in the child ends the stream: the parent raises
:class:`EstimatorProcessError` with the child's message when it reaches that sample.
"""
from __future__ import annotations

import multiprocessing
import time

CHUNK = 512          # samples per message through the pipe (about 5 s of a 100 Hz drive)


class EstimatorProcessError(RuntimeError):
    """The estimator failed in its process (not a refused sample: those come back as None)."""


def available() -> bool:
    """Whether this platform can fork (the child inherits the estimator and the samples)."""
    return 'fork' in multiprocessing.get_all_start_methods()


def _run(estimator, samples: list, send, chunk: int) -> None:
    """The child: every sample through ``estimator.process``, the outputs sent in order."""
    started = time.process_time()
    batch = []
    try:
        for fields in samples:
            try:
                batch.append(estimator.process(fields))
            except ValueError:
                batch.append(None)
            if len(batch) == chunk:
                send.send(('outputs', batch))
                batch = []
        send.send(('outputs', batch))
        send.send(('done', time.process_time() - started))
    except BaseException as exc:                     # noqa: BLE001 - reported to the parent
        send.send(('outputs', batch))
        send.send(('error', f'{type(exc).__name__}: {exc}'))
    finally:
        send.close()


class EstimatorProcess:
    """The estimator over ``samples`` (chassis field dicts, in the order offline feeds them) in
    a forked child; :meth:`next` gives each sample's outputs in that order."""

    def __init__(self, estimator, samples: list, chunk: int = CHUNK):
        if not available():
            raise EstimatorProcessError('this platform cannot fork: run offline with --jobs 1')
        context = multiprocessing.get_context('fork')
        self._receive, send = context.Pipe(duplex=False)
        self._process = context.Process(target=_run, args=(estimator, samples, send, chunk),
                                        name='offline-estimator', daemon=True)
        self._process.start()
        send.close()
        self._batch, self._at = [], 0
        self._left = len(samples)     # samples whose outputs the parent has not taken
        self._error = None
        self.seconds = 0.0            # the child's CPU time, known once it has finished

    def next(self):
        """The next sample's outputs (a list of TyreFrictionMeasurement field dicts), None for a
        refused sample; EstimatorProcessError if the child failed before it."""
        while self._at == len(self._batch):
            if self._error is not None:
                raise EstimatorProcessError(f'the estimator failed: {self._error}')
            try:
                kind, value = self._receive.recv()
            except EOFError:
                raise EstimatorProcessError('the estimator process ended early '
                                            f'(exit code {self._process.exitcode})') from None
            if kind == 'outputs':
                self._batch, self._at = value, 0
            elif kind == 'done':
                self.seconds = value
            else:
                self._error = value
        outputs = self._batch[self._at]
        self._at += 1
        self._left -= 1
        return outputs

    def close(self) -> None:
        """After the last sample: the child's CPU time (``seconds``) and its end. Before it (the
        parent stopped early): the child is stopped."""
        if self._left == 0 and self._error is None:
            try:
                while self._receive.poll(10.0):
                    kind, value = self._receive.recv()
                    if kind != 'outputs':
                        self.seconds = value if kind == 'done' else 0.0
                        break
            except (EOFError, OSError):
                pass
            self._process.join(timeout=10.0)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join()
        self._receive.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
