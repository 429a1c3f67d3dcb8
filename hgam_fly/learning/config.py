"""A training run's settings: :class:`TrainConfig`, the recipe, and ``--set FIELD=VALUE``.

    cfg = TrainConfig(profile="paper-2m1c", algo="hgam", seed=0, budget=450_000, out="runs/x", **recipe_settings())
    apply_setting(cfg, "ddpg.lr_actor=5e-5")
    cfg = config_from_dict(json.loads(Path("runs/x/config.json").read_text()))
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hgam_fly.learning.budget import RECIPE_BUDGET
from hgam_fly.learning.ddpg import DdpgSettings
from hgam_fly.learning.maac import MaacSettings


@dataclass
class TrainConfig:
    profile: str = "paper-2m1c"
    algo: str = "hgam"
    seed: int = 0
    budget: int = 2_000_000            # env steps (worlds x steps) to collect
    out: str = "runs/hgam"
    view: str | None = None
    team: str | None = None
    layout: str | None = None          # observation layout ("slots"/"set"; None: the profile's)
    family: str | None = None          # a mission family (hgam_fly.family) instead of one profile: every
                                       # mission drawn anew, the set layout, worlds padded to its largest team
    num_envs: int = 16
    n_step: int = 3                    # (paper)
    buffer: int = 100_000              # (paper)
    batch: int = 128                   # (paper)
    alpha: float = 0.6                 # (paper) PER priority exponent
    beta0: float = 0.4                 # PER importance exponent, annealed to 1 over the budget
    start_episodes: int = 50           # (paper) learning starts after this many episodes
    updates_per_step: float = 1.0      # learner updates (each role) per batched env step
    noise_start: float = 0.5           # Gaussian exploration noise on the heading
    noise_end: float = 0.05
    noise_decay_steps: int = 1_000_000
    target_every_episodes: int = 0     # 0: soft update after every learner update (§5.3)
    demo_policy: str | None = None     # "greedy"/"planner": demonstrations to start from (see docs/learning.md)
    demo_episodes: int = 128           # episodes of the demonstrator collected into the replay first
    demo_noise: float = 0.1            # Gaussian noise on the demonstrator's headings, for coverage
    bc_updates: int = 3000             # behaviour-cloning (actor) + policy-evaluation (critic) warm-up updates
    bc_lr: float = 1e-3                # actor learning rate of the cloning warm-up (supervised, so faster)
    bc_weight: float = 0.5             # weight of the BC term in the actor loss once RL starts...
    bc_decay_steps: int = 1_000_000    # ...decaying linearly to bc_floor over these env steps
    bc_floor: float = 0.0
    # the CUAVs' own floor (None: bc_floor): the CUAV's critic, with gamma 0.98, values charging
    # the MUAV beside it over flying to one about to run dry (docs/learning.md, "Where F falls
    # short"); a higher floor keeps it nearer a teacher that does fly there
    bc_floor_cuav: float | None = None
    teacher: str | None = None         # a stateless policy queried at every observation ("greedy-cover"):
    # greedy-cover's CUAV leaves the MUAV it charges for one out of range below this battery
    # fraction (0: never, the rule of the greedy-cover rows in the tables)
    teacher_rescue_battery: float = 0.0
    dagger_rounds: int = 4             # DAgger rounds (round r acts with the learner in a share 1 - 2^-r)...
    dagger_episodes: int = 64          # ...of this many episodes each...
    dagger_updates: int = 2000         # ...then this many cloning updates on every label so far
    critic_warmup: int = 2000          # critic-only updates on the learner's own data before RL starts
    shield: bool = True                # the learned actors' headings pass through the obstacle steering
                                       # shield (hgam_fly.baselines.shield.Shield) before the env
    validate_every: int = 100_000      # env steps between validations of the deterministic actors...
    validate_episodes: int = 32        # ...on this many validation episodes (seeds 10000..); the best
                                       # C so far is kept as checkpoint-best.pt
    keep_validated: bool = False       # also keep each validated checkpoint as checkpoint-<env steps>.pt
    # Learning signal only (the env's reward and every metric are unchanged): subtracted from the
    # reward of a MUAV on the step it runs dry. The paper's MUAV reward is mostly idle penalties,
    # so an episode ended early costs a MUAV nothing, or even saves it penalties: with p_idle
    # 0.05 and gamma 0.98, idling forever is worth -0.05 / 0.02 = -2.5, and any penalty above
    # that makes running dry worse than hovering on. 0: off.
    p_depleted: float = 0.0
    # ...and from every CUAV of a world in which a MUAV ran dry: a CUAV earns ~1.4 a step charging
    # whoever is near, so with gamma 0.98 staying by one MUAV while the other runs dry 60 steps
    # later beats a 27-step flight to rescue it unless the end costs more than ~30 (docs/learning.md).
    p_depleted_cuav: float = 0.0
    checkpoint_every_s: float = 300.0
    log_every_s: float = 20.0
    # the RL phase on this many Ray rollout actors of num_envs worlds each (0: the learner's own
    # env), each round rollout_steps batched steps; ray_address as --ray (hgam_fly.learning.rollouts)
    rollout_workers: int = 0
    rollout_steps: int = 25
    ray_address: str = "local"
    # where the learner's networks and batches live (hgam_fly.learning.device): "auto" takes the
    # GPU where torch sees one; the worlds, replay and rollout workers stay on the CPU
    device: str = "auto"
    ddpg: DdpgSettings = field(default_factory=DdpgSettings)   # hgam, maddpg (and gamma for every algo)
    maac: MaacSettings = field(default_factory=MaacSettings)


# The recipe that trains the shipped policies (docs/learning.md): DAgger from the stateless
# greedy-cover teacher behind the action shield, then CTDE fine-tuning with a decaying imitation
# term; 450k env steps in all. `hgam-fly train` uses it unless --from-scratch.
RECIPE = {"teacher": "greedy-cover", "budget": RECIPE_BUDGET, "dagger_rounds": 6, "dagger_episodes": 64,
          "dagger_updates": 3000, "critic_warmup": 3000, "noise_start": 0.2, "noise_decay_steps": 150_000,
          "bc_weight": 1.0, "bc_floor": 0.1, "bc_decay_steps": 150_000}
SCRATCH_BUDGET = 2_000_000


def recipe_settings() -> dict:
    """The recipe's settings without its budget: what a run of another budget starts from."""
    return {k: v for k, v in RECIPE.items() if k != "budget"}


def config_from_dict(d: dict) -> TrainConfig:
    """A :class:`TrainConfig` from its ``asdict`` form (``config.json``, or a Ray task's argument)."""
    d = dict(d)
    return TrainConfig(**{**d, "ddpg": DdpgSettings(**d.get("ddpg", {})), "maac": MaacSettings(**d.get("maac", {}))})


def apply_setting(cfg: TrainConfig, item: str) -> None:
    """Set one ``FIELD=VALUE`` (``ddpg.FIELD`` / ``maac.FIELD`` for the nested settings) on
    ``cfg``, converting the value to the field's type; ValueError names what is wrong."""
    import dataclasses

    if "=" not in item:
        raise ValueError(f"expected FIELD=VALUE, got {item!r}")
    key, text = item.split("=", 1)
    target, name = cfg, key.strip()
    if "." in name:
        head, name = name.split(".", 1)
        if head not in ("ddpg", "maac"):
            raise ValueError(f"unknown settings group {head!r} in {key!r}; groups: ddpg, maac")
        target = getattr(cfg, head)
    fields = {f.name: f for f in dataclasses.fields(target)}
    if name not in fields:
        raise ValueError(f"unknown setting {key!r}; known: {', '.join(sorted(fields))}")
    current = getattr(target, name)
    annotation = str(fields[name].type)           # "float | None": an optional number
    kind = type(current) if current is not None else (float if "float" in annotation else str)
    if "None" in annotation and text.lower() == "none":
        value = None
    elif kind is bool:
        value = text.lower() in ("1", "true", "yes", "on")
    elif kind in (int, float):
        try:
            value = kind(float(text)) if kind is int else kind(text)
        except ValueError:
            raise ValueError(f"{key} takes a number, got {text!r}") from None
    elif kind is str:
        value = text            # "none" is a value here (e.g. ddpg.set_encoder=none), not a missing one
    else:
        raise ValueError(f"{key} cannot be set from the command line")
    setattr(target, name, value)
