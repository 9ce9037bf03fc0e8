"""Live alteration: wrist samples in (LSL or a TCP line protocol), altered samples and joint angles out.

``LiveEngine`` is the transport-free core (segmentation, one online alterer per reach, gaps, stalls);
``LiveSession`` wires it to the transports; ``LiveMonitor`` is the thread-safe view an app shows;
``replay`` publishes recorded trials at their real rate. The chain's benchmarks are in :mod:`kinencode.bench.live`.
"""

from kinencode.live.engine import (END, FILLED, REACH, STALLED, TAIL, LiveConfig, LiveEngine, LiveMonitor, LiveSample,
                                   LiveStats, ReachSegmenter, segment_reaches)
from kinencode.live.protocol import LineBuffer, format_sample, parse_line
from kinencode.live.replay import replay, replay_signal
from kinencode.live.session import LiveSession
from kinencode.live.transport_lsl import machine_only_config

__all__ = ["END", "FILLED", "REACH", "STALLED", "TAIL", "LineBuffer", "LiveConfig", "LiveEngine", "LiveMonitor",
           "LiveSample", "LiveSession", "LiveStats", "ReachSegmenter", "format_sample", "machine_only_config", "parse_line",
           "replay", "replay_signal", "segment_reaches"]

