"""Running the designed controllers on a rig in real time: the links (:class:`RigLink`, with
UDP and serial transports, :mod:`~analysis.rig.links`) and their binary message format
(:mod:`~analysis.rig.protocol`); :func:`run_on_rig`, which paces a controller at its sample
period on a monotonic clock, keeps the :class:`Safety` limits (force, track, watchdog,
deadline, signals) and logs every sample in the identification log format
(:mod:`~analysis.rig.runner`); and :class:`SimulatedRig`, a plant served in real time over
the same protocol, so that all of it runs, and is tested, without hardware
(:mod:`~analysis.rig.simulated`)."""
from analysis.rig.links import ActuatorLink, RigLink, SerialLink, UdpLink, open_link
from analysis.rig.runner import RigRun, Safety, rig_controller, run_on_rig
from analysis.rig.simulated import SimulatedRig

__all__ = ["RigLink", "UdpLink", "SerialLink", "ActuatorLink", "open_link", "run_on_rig", "Safety", "RigRun",
           "rig_controller", "SimulatedRig"]
