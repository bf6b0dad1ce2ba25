"""The world's live inputs, declared once: payload, contact model, obstacles and the pull (docs/world.md).

Like `octarm_app.live.inputs` (which gathers these into its tables), each
declaration bounds what a browser may set: the World folder's widgets are
drawn from them, `UpdateParams` checks ``payload``, ``contact`` and
``obstacles`` changes against them (`check_world_change`), the pull commands
check their anchor and stiffness, and a preset whose world lies outside them
is not offered by the app (`check_world_fits`). The box they span is part of
the box the engine must simulate (tests/test_engine_box.py).
"""

from __future__ import annotations

from collections.abc import Mapping

from ..core.limits import FieldError
from ..core.params import ArmParams
from ..core.world import ContactModel, Obstacle
from ..kernels.layout import MAX_OBSTACLES
from .input_types import InvalidCommandError, NumberInput

PAYLOAD = NumberInput("payload", "payload [kg]", "kg", 0.0, 1.0, 0.01, 0.0)
CONTACT_STIFFNESS = NumberInput(
    "contact.stiffness", "contact stiffness [N/m]", "N/m", 1.0e3, 5.0e4, 100.0, 2.0e4
)
CONTACT_DAMPING = NumberInput("contact.damping", "contact damping [s/m]", "s/m", 0.0, 2.0, 0.01, 0.3)
CONTACT_FRICTION = NumberInput("contact.friction", "friction coefficient", "1", 0.0, 1.0, 0.01, 0.4)
CONTACT_INPUTS = {"stiffness": CONTACT_STIFFNESS, "damping": CONTACT_DAMPING, "friction": CONTACT_FRICTION}
# Where an obstacle may be put (a plane's point, a disc's centre), and a disc's size.
OBSTACLE_X = NumberInput("obstacle x", "obstacle x [m]", "m", -2.0, 2.0, 0.001, 0.0)
OBSTACLE_Z = NumberInput("obstacle z", "obstacle z [m]", "m", -2.0, 2.0, 0.001, 0.0)
DISC_RADIUS = NumberInput("disc radius", "disc radius [m]", "m", 0.01, 0.5, 0.005, 0.05)
# The pull (a spring from a point of the arm to an anchor the user drags), capped at PULL_MAX_FORCE.
PULL_STIFFNESS = NumberInput("pull_stiffness", "pull stiffness [N/m]", "N/m", 1.0, 200.0, 1.0, 50.0)
PULL_MAX_FORCE = 20.0  # [N] the pull's force is capped at this whatever the stretch
WORLD_INPUTS = (PAYLOAD, CONTACT_STIFFNESS, CONTACT_DAMPING, CONTACT_FRICTION, PULL_STIFFNESS)


def _check_position(name: str, value, specs=(OBSTACLE_X, OBSTACLE_Z)) -> None:
    for v, spec in zip(value, specs):
        try:
            spec.check(v)
        except InvalidCommandError as exc:
            raise InvalidCommandError(f"{name}: {exc}") from None


def check_obstacle(value: object, index: int = 0) -> Obstacle:
    """One obstacle (a `Plane`, a `Disc` or its dict) within the declared box, or `InvalidCommandError`."""
    name = f"obstacles[{index}]"
    try:
        obstacle = Obstacle.of(value)  # type: ignore[arg-type]  (any value: Obstacle.of refuses the rest)
    except (FieldError, TypeError, ValueError) as exc:
        raise InvalidCommandError(f"{name}: {exc}") from None
    if obstacle.point is not None:
        _check_position(f"{name}.point", obstacle.point)
    if obstacle.center is not None:
        _check_position(f"{name}.center", obstacle.center)
    if obstacle.radius is not None:
        try:
            DISC_RADIUS.check(obstacle.radius)
        except InvalidCommandError as exc:
            raise InvalidCommandError(f"{name}.radius: {exc}") from None
    return obstacle


def check_obstacles(value: object) -> tuple[Obstacle, ...]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (tuple, list)):
        raise InvalidCommandError(f"obstacles must be a sequence of planes and discs, got {value!r:.80}")
    if len(value) > MAX_OBSTACLES:
        raise InvalidCommandError(f"obstacles holds at most {MAX_OBSTACLES} entries, got {len(value)}")
    return tuple(check_obstacle(item, i) for i, item in enumerate(value))


def check_contact(value: object) -> ContactModel:
    """A `ContactModel` (or a dict of its fields) whose stiffness, damping and friction are declared ones."""
    try:
        if isinstance(value, Mapping):
            value = ContactModel(**dict(value))
        if not isinstance(value, ContactModel):
            raise InvalidCommandError(f"contact must be a ContactModel or its dict, got {value!r:.80}")
    except (FieldError, TypeError) as exc:
        raise InvalidCommandError(f"contact: {exc}") from None
    for name, spec in CONTACT_INPUTS.items():
        spec.check(getattr(value, name))
    return value


def check_world_change(key: str, value: object) -> object:
    """A world field of an `UpdateParams`, checked: ``payload``, ``contact`` or ``obstacles``."""
    if key == "payload":
        return PAYLOAD.check(value)
    if key == "contact":
        return check_contact(value)
    if key == "obstacles":
        return check_obstacles(value)
    raise InvalidCommandError(f"{key!r} is not a world parameter (payload, contact, obstacles)")


def check_world_fits(params: ArmParams) -> None:
    """Refuse a world the World folder cannot show: `InvalidCommandError` naming the field."""
    world = (("payload", params.payload), ("contact", params.contact), ("obstacles", params.obstacles))
    for key, value in world:
        try:
            check_world_change(key, value)
        except InvalidCommandError as exc:
            raise InvalidCommandError(f"{key}: {exc}") from None
