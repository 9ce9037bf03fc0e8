"""Live alteration: wrist samples in (LSL or a TCP line protocol), altered samples and joint angles out.

One idea per module:

* ``engine`` -- :class:`LiveEngine`, the transport-free core (one online alterer per reach, gaps, stalls), its
  :class:`Mode`;
* ``segment`` -- :class:`ReachSegmenter`, the causal reach cuts (:func:`segment_reaches` on a recording);
* ``config`` -- :class:`LiveConfig`, the settings; ``sample`` -- :class:`LiveSample` and its flags;
* ``monitor`` -- :class:`LiveMonitor` and :class:`LiveStats`, the thread-safe view an app shows;
* ``session`` -- :class:`LiveSession`, the engine wired to the transports (``transport_lsl``, ``transport_tcp``,
  the line ``protocol``);
* ``replay`` -- recorded trials published at their real rate. The chain is benchmarked in :mod:`kinencode.bench.live`.
"""

from kinencode.live.config import LiveConfig
from kinencode.live.engine import LiveEngine, Mode
from kinencode.live.monitor import LiveMonitor, LiveStats
from kinencode.live.protocol import LineBuffer, format_sample, parse_line
from kinencode.live.replay import replay, replay_signal
from kinencode.live.sample import END, FILLED, REACH, STALLED, TAIL, LiveSample
from kinencode.live.segment import Event, ReachSegmenter, segment_reaches
from kinencode.live.session import LiveSession
from kinencode.live.transport_lsl import machine_only_config

__all__ = ["END", "FILLED", "REACH", "STALLED", "TAIL", "Event", "LineBuffer", "LiveConfig", "LiveEngine",
           "LiveMonitor", "LiveSample", "LiveSession", "LiveStats", "Mode", "ReachSegmenter", "format_sample",
           "machine_only_config", "parse_line", "replay", "replay_signal", "segment_reaches"]

