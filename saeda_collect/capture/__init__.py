"""Recording: one reader thread per sensor, bounded queues, one session writer."""

from saeda_collect.capture.recorder import CaptureResult, LiveStatus, Recorder, SensorStatus, stop_on_signals
from saeda_collect.capture.run import record, simulated_capture_rig

__all__ = ["CaptureResult", "LiveStatus", "Recorder", "SensorStatus", "record", "simulated_capture_rig", "stop_on_signals"]
