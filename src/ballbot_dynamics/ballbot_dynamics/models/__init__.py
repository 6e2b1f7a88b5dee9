"""Model builders: ``build(params) -> Model`` per module (parameters already validated)."""
from . import ballbot_3d, ballbot_3d_arms, cart_pole, planar_ballbot

BUILDERS = {
    "cart_pole": cart_pole.build,
    "planar_ballbot": planar_ballbot.build,
    "ballbot_3d": ballbot_3d.build,
    "ballbot_3d_arms": ballbot_3d_arms.build,
}

__all__ = ["BUILDERS"]
