"""MR-CUSSP mission for the Robotarium (the template of ``mrcussp robotarium export``).

``mrcussp robotarium export`` copies this file and replaces the block between the two
``mission data`` markers with one mission's waypoints, landmarks and belief. The written
script imports only numpy and the Robotarium's ``rps`` package, so it can be submitted as it
is (its annotations use only builtins, numpy and rps for that reason).

Grid -> arena: one grid cell is a 0.2 m square. The grid is centred on the arena, whose
origin (0, 0) is its centre, x to the right, y up (a 16 x 10 grid fills the 3.2 m x 2.0 m
arena exactly). Cell ``(col, row)`` (MovingAI convention: row 0 is the map's top line) has its
centre at ``x = (col - (COLUMNS - 1) / 2) * 0.2``, ``y = ((ROWS - 1) / 2 - row) * 0.2``; on a
16 x 10 grid, cell (0, 0) is at (-1.5, 0.9) and the origin is the corner shared by cells
(7, 4), (8, 4), (7, 5) and (8, 5).

Execution, step by step as the plan is synchronised: every robot drives from its step
``t - 1`` cell to its step ``t`` cell; the next step starts only when every robot is within
``ARRIVED`` of its waypoint. A robot whose step ``t`` cell is held at ``t - 1`` by another
robot waits until that robot's centre is half a cell out of it (robots in a cycle of such
waits move together). Velocities come from the simulator's unicycle position controller,
pass its unicycle barrier certificate, and are scaled down together so that no wheel of the
GTernal exceeds ``SPEED_MARGIN`` of its speed limit.
"""

import numpy as np
import rps.robotarium as robotarium
from rps.utilities.barrier_certificates import create_unicycle_barrier_certificate
from rps.utilities.controllers import create_si_position_controller
from rps.utilities.transformations import create_si_to_uni_mapping

# --- mission data (generated) ---
TITLE = "template"
SHOW_FIGURE = True
SIM_IN_REAL_TIME = True
COLUMNS, ROWS = 16, 10
ROBOTS = ["r0"]
#: WAYPOINTS[t][i]: robot i's cell (col, row) at step t
WAYPOINTS = [[(0, 0)], [(1, 0)]]
#: WAIT_FOR[t][i]: robots that must leave robot i's step-t cell before it enters
WAIT_FOR: list[list[list[int]]] = [[[]], [[]]]
OBSTACLES = [(4, 2)]
#: (name, slot cells)
LANDMARKS = [("cave", [(8, 1)])]
CONTEXTS = ["a", "b"]
#: (step, probabilities in CONTEXTS order): the belief from that step on
BELIEF = [(0, [0.5, 0.5])]
# --- end of mission data ---

CELL = 0.2  # metres per grid cell
SAFETY_RADIUS = 0.12  # the barrier certificate's safety radius (its default)
PROJECTION = 0.02  # look-ahead point; robots parked in adjacent cells stay certified safe
GAIN = 2.0  # 1/s: velocity per metre of position error
SPEED = 0.15  # m/s: the position controller's speed limit (the GTernal's is 0.2)
ARRIVED = 0.02  # metres: a robot is at its waypoint
SETTLED = 0.01  # metres: at the end, every robot is this close to its goal
LEFT = 0.5 * CELL  # metres: a robot has left its cell
SPEED_MARGIN = 0.9  # fraction of the GTernal's wheel-speed limit used
MAX_ITERATIONS_PER_STEP = 1500  # 50 s at 0.033 s per iteration


def to_arena(cell: tuple[int, int]) -> tuple[float, float]:
    """Centre (x, y) in metres of grid cell (col, row)."""
    col, row = cell
    return ((col - (COLUMNS - 1) / 2) * CELL, ((ROWS - 1) / 2 - row) * CELL)


def points(t: int) -> np.ndarray:
    """2 x N array of the robots' waypoints at step t."""
    return np.array([to_arena(c) for c in WAYPOINTS[t]]).T


def initial_headings() -> list[float]:
    """Each robot faces its first move (0, along +x, if it never moves)."""
    out = []
    for i in range(len(ROBOTS)):
        heading = 0.0
        for t in range(1, len(WAYPOINTS)):
            if WAYPOINTS[t][i] != WAYPOINTS[0][i]:
                (x0, y0), (x1, y1) = to_arena(WAYPOINTS[0][i]), to_arena(WAYPOINTS[t][i])
                heading = float(np.arctan2(y1 - y0, x1 - x0))
                break
        out.append(heading)
    return out


def limit_wheels(r: robotarium.Robotarium, dxu: np.ndarray) -> np.ndarray:
    """Scale every robot's (v, w) by one factor so that no wheel exceeds the margin.

    A common factor keeps the barrier certificate's pairwise constraints satisfied."""
    wheel = (np.abs(dxu[0, :]) + 0.5 * r.base_length * np.abs(dxu[1, :])) / r.wheel_radius
    limit = SPEED_MARGIN * r.max_wheel_velocity
    peak = float(np.max(wheel)) if wheel.size else 0.0
    return dxu * (limit / peak) if peak > limit else dxu


def draw_mission(r: robotarium.Robotarium) -> "BeliefPanel | None":
    """Obstacles, landmark slots, goals and a belief panel on the arena (as in Fig. 5)."""
    if not SHOW_FIGURE:
        return None
    ax = r.axes
    h = CELL / 2
    for cell in OBSTACLES:
        x, y = to_arena(cell)
        ax.fill([x - h, x + h, x + h, x - h], [y - h, y - h, y + h, y + h], color="0.55", zorder=0)
    for name, slots in LANDMARKS:
        for cell in slots:
            x, y = to_arena(cell)
            ax.plot(
                [x - h, x + h, x + h, x - h, x - h],
                [y - h, y - h, y + h, y + h, y - h],
                color="tab:orange",
                lw=1.5,
                zorder=1,
            )
        x, y = to_arena(slots[0])
        ax.text(x - h, y + h + 0.01, name, fontsize=7, color="tab:orange", zorder=1)
    goals = points(len(WAYPOINTS) - 1)
    ax.scatter(goals[0, :], goals[1, :], marker="*", s=120, color="tab:green", zorder=1)
    return BeliefPanel(r)


PANEL = (-1.55, 0.95)  # top-left corner of the belief panel, metres


def _row(k: int) -> float:
    """Height of context k's belief bar."""
    return PANEL[1] - 0.1 - 0.07 * k


def _bar(y: float, p: float) -> tuple[list[float], list[float]]:
    """Corners (xs, ys) of a belief bar of probability p at height y."""
    x0, x1 = PANEL[0], PANEL[0] + 0.4 * p
    return [x0, x1, x1, x0], [y, y, y + 0.05, y + 0.05]


class BeliefPanel:
    """The belief panel's artists: one bar and one label per context, and a title."""

    def __init__(self, r: robotarium.Robotarium) -> None:
        ax = r.axes
        drawn = [
            (
                ax.fill(*_bar(_row(k), 0.0), color="tab:blue", alpha=0.7, zorder=3)[0],
                ax.text(PANEL[0] + 0.42, _row(k), name, fontsize=7, zorder=3),
            )
            for k, name in enumerate(CONTEXTS)
        ]
        self.bars = [bar for bar, _ in drawn]
        self.labels = [label for _, label in drawn]
        self.title = ax.text(
            PANEL[0], PANEL[1] - 0.03, "belief", fontsize=7, weight="bold", zorder=3
        )
        ax.text(PANEL[0], -0.98, TITLE, fontsize=6, zorder=3)


def show_belief(art: BeliefPanel | None, t: int) -> None:
    """Redraw the belief bars for step t (the latest BELIEF entry at or before t)."""
    if art is None:
        return
    probs = BELIEF[0][1]
    for step, then in BELIEF:
        if step <= t:
            probs = then
    for k, (bar, label, name, p) in enumerate(
        zip(art.bars, art.labels, CONTEXTS, probs, strict=True)
    ):
        xs, ys = _bar(_row(k), p)
        bar.set_xy(list(zip(xs, ys, strict=True)))
        label.set_text(f"{name} {p:.2f}")
    art.title.set_text(f"belief at step {t}")


class Control:
    """One control step: the simulator's single-integrator position controller, its mapping
    to unicycle (v, w) and the unicycle barrier certificate, applied in that order."""

    def __init__(self) -> None:
        # The centre's position error drives a point PROJECTION ahead of it (the simulator's
        # single-integrator controller and mapping); at rest that point is the centre's error
        # away, so the centre itself converges on the waypoint.
        self.position = create_si_position_controller(
            x_velocity_gain=GAIN, y_velocity_gain=GAIN, velocity_magnitude_limit=SPEED
        )
        self.si_to_uni, _ = create_si_to_uni_mapping(projection_distance=PROJECTION)
        self.barrier = create_unicycle_barrier_certificate(
            safety_radius=SAFETY_RADIUS, projection_distance=PROJECTION
        )

    def __call__(self, x: np.ndarray, target: np.ndarray) -> np.ndarray:
        return self.barrier(self.si_to_uni(self.position(x[:2, :], target), x), x)


def drive(
    r: robotarium.Robotarium,
    x: np.ndarray,
    control: Control,
    here: np.ndarray,
    goal: np.ndarray,
    waits: list[list[int]],
    tolerance: float,
) -> tuple[np.ndarray, bool]:
    """Drive every robot from ``here`` to ``goal`` (2 x N); returns (poses, arrived)."""
    n = len(ROBOTS)
    released = [not w for w in waits]
    for _ in range(MAX_ITERATIONS_PER_STEP):
        for i, others in enumerate(waits):
            if not released[i]:
                gone = [np.linalg.norm(x[:2, j] - here[:, j]) >= LEFT for j in others]
                released[i] = all(gone)
        target = np.where(np.array(released)[None, :], goal, here)
        error = np.linalg.norm(x[:2, :] - goal, axis=0)
        if all(released) and np.all(error <= tolerance):
            return x, True
        dxu = limit_wheels(r, control(x, target))
        r.set_velocities(np.arange(n), dxu)
        r.step()
        x = r.get_poses()
    return x, False


def main() -> None:
    n = len(ROBOTS)
    start = points(0)
    initial = np.vstack([start, np.array(initial_headings())[None, :]])
    r = robotarium.Robotarium(
        number_of_robots=n,
        show_figure=SHOW_FIGURE,
        initial_conditions=initial,
        sim_in_real_time=SIM_IN_REAL_TIME,
    )
    control = Control()
    art = draw_mission(r)
    show_belief(art, 0)
    x = r.get_poses()
    for t in range(1, len(WAYPOINTS)):
        x, ok = drive(r, x, control, points(t - 1), points(t), WAIT_FOR[t], ARRIVED)
        if not ok:
            print(f"step {t}: not every robot reached its waypoint in time")
        show_belief(art, t)
    last = points(len(WAYPOINTS) - 1)
    still: list[list[int]] = [[] for _ in range(n)]
    x, ok = drive(r, x, control, last, last, still, SETTLED)
    if not ok:
        print("end: not every robot settled at its goal")
    r.call_at_scripts_end()


if __name__ == "__main__":
    main()
