"""Live missions: CIMOP online over zenoh, then LCBS to the goals; persisted in SQLite.

- :mod:`~service.missions.state`: the typed state (persisted record, robots);
- :mod:`~service.missions.events`: the event log and its bounded stream readers;
- :mod:`~service.missions.mission`: a mission's inputs from the hub, checks and reports;
- :mod:`~service.missions.speculation`: speculative stage 2;
- :mod:`~service.missions.progress`: anytime stage-2 progress from the solver process;
- :mod:`~service.missions.execution`: dispatch, wait, sense;
- :mod:`~service.missions.controller`: the rounds (:class:`Mission`);
- :mod:`~service.missions.manager`: every mission of the process
  (:class:`MissionManager`);
- :mod:`~service.missions.credentials`: per-robot zenoh credentials.
"""

from service.missions.controller import Mission
from service.missions.events import StreamLimits, TooManyStreams
from service.missions.execution import joint_plan_json
from service.missions.manager import Caps, MissionManager, TooManyMissions
from service.missions.mission import MissionConfig, MissionError

__all__ = [
    "Caps",
    "Mission",
    "MissionConfig",
    "MissionError",
    "MissionManager",
    "StreamLimits",
    "TooManyMissions",
    "TooManyStreams",
    "joint_plan_json",
]
