"""Parameters of ``can_bridge``: one table for defaults, units, ranges and descriptions.

The node declares each entry with a ParameterDescriptor built from it (ranges for numbers, the
allowed values for a choice), as estimator_node does from params.PARAMETERS.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class BridgeParameter:
    default: object
    unit: str
    description: str
    minimum: float | None = None      # inclusive, numbers only
    maximum: float | None = None
    choices: tuple = ()


PARAMETERS: dict[str, BridgeParameter] = {
    'dbc_file': BridgeParameter('', 'path', 'DBC file of the car; empty: the simulated car\'s (config/friction_sim.dbc)'),
    'mapping_file': BridgeParameter('', 'path', 'mapping of ChassisSignals fields to DBC signals (docs/can.md); '
                                    'empty: the simulated car\'s (config/friction_sim_can.yaml)'),
    'interface': BridgeParameter('socketcan', '-', 'python-can interface: socketcan on a car, virtual in tests '
                                 '(any python-can interface name is accepted)'),
    'channel': BridgeParameter('can0', '-', 'python-can channel (socketcan: the network device)'),
    'bitrate': BridgeParameter(0, 'bit/s', 'bus bitrate for interfaces that set it; 0: leave it as configured '
                               '(socketcan: `ip link`)', 0, 8_000_000),
    'publish_rate': BridgeParameter(100.0, 'Hz', '/vehicle/chassis messages per second, one at every whole '
                                    '1/rate of the frames\' receive clock from the latest value of every signal, '
                                    'stamped with that instant', 1.0, 1000.0),
    'reconnect_period': BridgeParameter(1.0, 's', 'wait between attempts to reopen a bus that went away',
                                        0.05, 60.0),
    'sample_delay': BridgeParameter(0.01, 's', 'each sample is published this long after its instant, from the '
                                    'frames received before the instant; the bus reader wakes then, once per sample, '
                                    'and takes every frame queued since its last look (wake-ups per sample, not per '
                                    'frame). A frame received before an instant but read after its sample went out '
                                    'is counted late_frames and held by the next sample', 0.0, 0.1),
    'samples_per_read': BridgeParameter(4, 'samples', 'the bus reader wakes once per this many samples and '
                                        'publishes them together: fewer wake-ups (CPU) for up to '
                                        '(samples_per_read - 1) / publish_rate more latency; the samples\' '
                                        'instants and contents do not change', 1, 50),
    'receive_filter': BridgeParameter(True, '-', 'let only the CAN IDs the mapping reads through, where the '
                                      'interface filters in the kernel or the adapter (socketcan: a CAN_RAW_FILTER); '
                                      'false: every frame reaches the bridge and unknown_id counts the others'),
    'frame_id': BridgeParameter('base_link', '-', 'header frame_id of /vehicle/chassis'),
    'queue_depth': BridgeParameter(100, 'messages', 'depth of the reliable /vehicle/chassis publisher queue',
                                   1, 100000),
}
