"""Cell layer: the motion streamer and the servo master in one process, without ROS.

* :mod:`.hub`: :class:`~.hub.DriveHub`, the process's one servo.DriveSystem, shared by the
  streamer and the node that owns it
* :mod:`.sync_clock`: :class:`~.sync_clock.SyncClock`, the streamer's clock in SYNC cycles,
  and :func:`~.sync_clock.feedback_delay_cycles`
* :mod:`.sent_setpoints`: :class:`~.sent_setpoints.SentSetpoints`, the setpoints queued per SYNC
  (to match feedback with its setpoint)
* :mod:`.consistency`: the geometry x motion x servo configuration checks
* :mod:`.process`: process-wide settings from the servo configuration
* :mod:`.errors`: the layer's exceptions (:class:`~.errors.CellError` and below)

The modules are imported one by one (this file imports none of them), so that the exceptions
load without the servo and motion layers.
"""
