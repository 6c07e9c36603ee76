"""The sections of a parameter profile, one frozen dataclass each, with every key's meaning and default
(:mod:`carl_lib.config.loader` reads them from ``params/<profile>.yaml``), and the facts about keys the digests
need (which keys joined a section later, which belong to the free-flow hold and to SUMO's speed cap)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from carl_lib.limits import MAX_N_VEHICLES, MAX_STEP_S, MAX_TOTAL_STEPS, MIN_STEP_S


class ConfigError(ValueError):
    """A profile is missing, malformed, or holds a key that does not exist."""


def _check_range(value: tuple, where: str) -> None:
    """An optional (lo, hi) pair: empty, or two numbers with lo <= hi."""
    if value and (len(value) != 2 or value[0] > value[1]):
        raise ConfigError(f"{where} must be empty or [lo, hi] with lo <= hi, got {list(value)}")


@dataclass(frozen=True)
class RingConfig:
    """The single-lane ring road and its simulation clock."""

    length_m: float = 260.0
    """Lap length L in metres (exact: the network is built with explicit edge lengths)."""
    n_vehicles: int = 22
    """Vehicles on the ring, HVs and RVs together."""
    speed_limit_mps: float = 30.0
    """Lane speed limit and vehicle maximum speed."""
    step_s: float = 0.1
    """Simulation step (Euler update)."""
    vehicle_length_m: float = 5.0
    """Vehicle length; the bumper-to-bumper gap is the front-bumper distance minus this."""
    initial_speed_mps: float = 0.0
    """Speed of every vehicle at t = 0."""
    warmup_steps: int = 2500
    """Steps during which RVs drive as IDM HVs before their own controller takes over."""
    bunching_m: float = 0.0
    """Vehicles start evenly over L - bunching_m, leaving this much more room ahead of the last one (the RV platoon's
    front); the original's RL runs started with FLOW's bunching 50 (facts §1)."""
    bunching_scope: Literal["all", "rl"] = "all"
    """Runs that start bunched: "all", or only RL runs, training included (the original; classic runs started
    evenly over the whole ring)."""

    def __post_init__(self) -> None:
        for key in ("length_m", "step_s", "vehicle_length_m", "n_vehicles"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"ring.{key} must be positive, got {getattr(self, key)}")
        if not MIN_STEP_S <= self.step_s <= MAX_STEP_S:  # SUMO refuses a shorter step, in a worker's traceback
            raise ConfigError(f"ring.step_s must lie in [{MIN_STEP_S}, {MAX_STEP_S}] s, got {self.step_s}")
        if self.n_vehicles > MAX_N_VEHICLES:
            raise ConfigError(f"ring.n_vehicles must be at most {MAX_N_VEHICLES:,}, got {self.n_vehicles:,}")


@dataclass(frozen=True)
class IDMParams:
    """Intelligent Driver Model of the human vehicles, with FLOW's Gaussian acceleration noise."""

    a: float = 1.0
    """Maximum acceleration (m/s^2)."""
    b: float = 1.5
    """Comfortable deceleration (m/s^2)."""
    T: float = 1.0
    """Desired time headway (s)."""
    delta: float = 4.0
    """Acceleration exponent."""
    s0: float = 2.0
    """Minimum gap (m)."""
    v0: float = 30.0
    """Desired speed (m/s)."""
    noise_sigma: float = 0.2
    """Noise: a += sqrt(dt) * N(0, sigma) every step."""


@dataclass(frozen=True)
class RVConfig:
    """Settings shared by every robot-vehicle controller."""

    accel_bound_mps2: float = 3.0
    """RV accelerations are clipped to [-bound, bound]."""
    wu_placement: Literal["platoon", "dispersed"] = "platoon"
    """Where Wu et al.'s RVs start above one RV: one platoon, as the paper says of every method, or dispersed among
    the humans as the original placed them (facts §1; :data:`carl_lib.sim.ring.WU_HUMAN_BLOCKS`)."""
    warmup_driver: Literal["idm", "sumo_idm"] = "idm"
    """Who drives the RVs during warm-up: "idm", the humans' IDM with noise; "sumo_idm", SUMO's own IDM of the
    failsafe's vType, noise-free, for every RV the original's RL environment left to SUMO (every RV of an RL run but
    a frozen CARL leader ahead of followers, which drove the humans' IDM; facts §1)."""


@dataclass(frozen=True)
class FailsafeConfig:
    """A cap on the commanded speed, as SUMO's speed mode 25 of the original runs capped it."""

    scope: Literal["all", "hv", "none"] = "all"
    """Vehicles whose next speed is capped: "all", "hv" (human vehicles only) or "none"."""
    model: Literal["krauss", "sumo_idm"] = "krauss"
    """The cap: "krauss", the largest speed from which the vehicle can still stop behind a leader braking as hard;
    "sumo_idm", the speed SUMO's own IDM of the vType drives next, which is what speed mode 25 capped at in the
    original (its vTypes had carFollowModel IDM, facts §1; :mod:`carl_lib.sim.sumo_idm`)."""
    decel_mps2: float = 4.5
    """The vType's decel: the braking "krauss" assumes for the vehicle and its leader, the IDM's b of "sumo_idm"."""
    accel_mps2: float = 2.6
    """The vType's accel, the IDM's a of "sumo_idm" (facts §1: SUMO's default 2.6)."""
    tau_s: float = 1.0
    """The vType's tau, the IDM's time headway of "sumo_idm" (facts §1)."""
    min_gap_m: float = 0.1
    """The vType's minGap: the gap the cap keeps at a standstill (the original's SUMO minGap at test)."""
    wu_rv_min_gap_m: float = 0.0
    """minGap of Wu et al.'s RVs (the original left them SUMO's default 2.5, facts §1; the paper is silent); 0: the
    same ``min_gap_m`` as every RV."""


@dataclass(frozen=True)
class FollowerStopperParams:
    """FollowerStopper (Stern et al. 2018)."""

    dx0_m: tuple[float, float, float] = (4.5, 5.25, 6.0)
    """Base thresholds Delta x_k^0 of the three regions."""
    d_mps2: tuple[float, float, float] = (1.5, 1.0, 0.5)
    """Decelerations d_k that widen the thresholds with the closing speed."""
    desired_speed_mps: float = 4.55
    """Command speed U in free conditions."""
    third_branch_uses_ego_speed: bool = False
    """Use the ego speed in (U - v) of the third region, as the original code did, instead of the paper's v."""


@dataclass(frozen=True)
class PIWSParams:
    """Proportional-integral controller with saturation (Stern et al. 2018)."""

    history_steps: int = 379
    """Length of the speed history whose mean is the target speed U."""
    v_catch_mps: float = 1.0
    """Catch-up speed added when the gap is large."""
    g_lower_m: float = 7.0
    """Gap below which no catch-up speed is added."""
    g_upper_m: float = 30.0
    """Gap above which the full catch-up speed is added."""
    gamma_m: float = 2.0
    """Width of the blending region of alpha."""
    max_accel_mps2: float = 2.6
    """Upper bound on the commanded acceleration before the RV clip."""


@dataclass(frozen=True)
class BCMParams:
    """Bilateral control module (Horn 2013)."""

    k_d: float = 1.0
    """Gain on the difference of leader and follower gaps."""
    k_v: float = 1.0
    """Gain on the difference of leader and follower relative speeds."""
    k_c: float = 1.0
    """Gain on the desired-speed error."""
    desired_speed_mps: float = 4.55
    """Desired speed v_des."""


@dataclass(frozen=True)
class LACCParams:
    """Linear adaptive cruise control, constant time-headway (Rajamani 2011)."""

    k1: float = 0.3
    """Gain on the gap error e_x = s - h v."""
    k2: float = 0.4
    """Gain on the relative speed to the leader."""
    h_s: float = 1.0
    """Desired time gap."""
    tau_s: float = 0.1
    """First-order lag of the actuator."""
    command_delay_steps: int = 1
    """1: a_t uses a_cmd of t-1 (the paper); 0: the current command (the original code)."""


@dataclass(frozen=True)
class PerturbationConfig:
    """Acceleration perturbations of the human vehicles (CARL's hybrid model)."""

    frequency_scope: Literal["per_hv", "shared_total"] = "per_hv"
    """"per_hv": each HV draws its own count per period; "shared_total": one count for all HVs (original)."""
    frequency_range: tuple[int, int] = (10, 30)
    """Inclusive range of the uniformly drawn count per frequency period."""
    frequency_period_s: float = 360.0
    """Period the count refers to; counts scale with the perturbation window."""
    frequency_multiplier: int = 1
    """Each drawn count is multiplied by this (the original's last commit: 5, its hard-coded network scaler, facts
    §3; the Table era and the paper: 1)."""
    intensity_range_mps2: tuple[float, float] = (-3.0, 3.0)
    """Uniform range of the sampled intensity."""
    intensity_min_abs_mps2: float = 0.0
    """Intensities with a smaller magnitude are redrawn (original: 1.0)."""
    rl_intensity_range_mps2: tuple[float, ...] = ()
    """Intensity range of runs of RL methods; empty: ``intensity_range_mps2`` (the original braked only there,
    U(-3, -1))."""
    close_headway_m: float = 5.0
    """At or below this gap a perturbed HV takes the behavioural-cloning model's acceleration."""
    bc_model_path: str = ""
    """The behavioural-cloning model (notebook 03); empty: none, the sampled intensity applies at every gap."""
    data_ranges: Literal["real_only", "always", "never"] = "real_only"
    """Whether ring runs take tau and frequency ranges from notebook 04: "real_only" (only when derived from real
    I-24 MOTION data, not the synthetic stand-in), "always" or "never"."""
    tau_min_s: float = 0.1
    """Shortest perturbation duration."""
    tau_max_s: float = 2.5
    """Longest perturbation duration."""
    duration_mode_trend: Literal["negative", "positive"] = "negative"
    """"negative": stronger perturbations have shorter modal durations (paper); "positive": the original."""
    start_step: int = 8000
    """First step of the perturbation window."""
    end_step: int = 11600
    """Step after the last one of the perturbation window."""

    def __post_init__(self) -> None:
        _check_range(self.rl_intensity_range_mps2, "perturbation.rl_intensity_range_mps2")


@dataclass(frozen=True)
class ImitationConfig:
    """The behavioural-cloning model (notebook 03)."""

    training_headway_m: float = 10.0
    """The deployed model trains on samples with a bumper-to-bumper gap up to this (the original: a headway of
    10 m)."""
    deployed: Literal["close", "all"] = "close"
    """Which model the ring uses: "close" (headway <= training_headway_m) or "all" headways."""
    target_clip_mps2: float = 10.0
    """Training targets are clipped to +-this (facts §6)."""
    epochs: int = 400
    """Training epochs; the weights of the epoch with the lowest validation loss are kept (facts §6)."""
    learning_rate: float = 1e-3
    """Adam learning rate of the MSE training (facts §6)."""
    weight_decay: float = 1e-5
    """Adam weight decay (facts §6)."""
    batch_size: int = 128
    """Minibatch size (facts §6)."""
    dropout: float = 0.1
    """Dropout after the first two hidden layers, in training only (facts §6)."""
    val_fraction: float = 0.15
    """Seeded random share of the samples held out for validation (facts §6)."""
    max_training_samples: int = 200000
    """A seeded random subset of at most this many samples trains each model."""


@dataclass(frozen=True)
class EventsConfig:
    """Acceleration events of the car-following samples, and the perturbation statistics taken from them
    (notebook 04)."""

    threshold_mps2: float = 0.5
    """Acceleration events: |a| at least this."""
    merge_gap_s: float = 0.2
    """Same-sign events this close are one event."""
    min_following_s: float = 60.0
    """Vehicles followed for less than this do not enter the frequency statistics."""
    quantiles: tuple[float, float] = (0.05, 0.95)
    """tau_min, tau_max and the frequency range are these quantiles of the observed values."""


@dataclass(frozen=True)
class RLConfig:
    """RL robot vehicles: observations, rewards (paper weights; the original's selectable), training."""

    horizon_steps: int = 4500
    """RL steps per training episode, after the ring's warm-up."""
    speed_norm_mps: float = 15.0
    """Observed speeds and relative speeds are divided by this."""
    position_norm_m: float = 260.0
    """Observed relative positions (centre to centre) are divided by this."""
    follower_speed_norm_mps: float = 10.0
    """Followers' relative speeds are divided by this."""
    efficiency_speed: Literal["own", "mean"] = "own"
    """Speed term of the efficiency reward: "own" RV speed (paper) or "mean" of all vehicles (original)."""
    efficiency_speed_weight: float = 0.75
    """Efficiency: weight of the speed term, per m/s (paper 0.75; the original 1.0)."""
    efficiency_accel_weight: float = 2.0
    """Efficiency: weight of the acceleration penalty, - weight |a| (paper 2)."""
    lambda1: float = -10.0
    """Efficiency: accelerating while Congested costs min(-1, lambda1 |a|)."""
    lambda2: float = -10.0
    """Efficiency: braking while Leaving costs lambda2 |a|."""
    safety_speed_weight: float = 0.15
    """Safety: weight of the mean speed of all vehicles, per m/s (paper 0.15; the original 0.2)."""
    safety_accel_weight: float = 4.0
    """Safety: weight of the acceleration penalty, - weight |a| (paper 4)."""
    lambda3: float = -5.0
    """Safety: Forming costs min(-1, lambda3 |a|)."""
    safety_forming_needs_nonneg_accel: bool = False
    """The original charged the Forming term only when a >= 0."""
    lambda4: float = -2.0
    """Follower: weight of dp, the centre-to-centre distance (m) to its immediate leader (paper lambda4)."""
    lambda5: float = 4.0
    """Follower: weight of dv = v_leader - v_self, to its immediate leader (paper lambda5)."""
    lambda6: float = -4.0
    """Follower: weight of its |a| (paper lambda6)."""
    lambda7: float = 10.0
    """Follower: constant added every step (paper lambda7)."""
    follower_abs_relative_speed: bool = False
    """The original used -4 |dv| where the paper writes lambda5 dv."""
    reward_accel: Literal["action", "applied"] = "action"
    """The a_t of the rewards: "action" (the agent's acceleration, clipped to the bound) or "applied" (after the
    safe-speed cap and the stop at v = 0, which an agent can lean on: full throttle behind its leader costs nothing)."""
    wu_speed_weight: float = 0.2
    """Wu: weight of the mean speed of all vehicles, per m/s (facts §2.6)."""
    wu_accel_weight: float = 4.0
    """Wu: weight of the penalty on the RVs' mean |a| (facts §2.6)."""
    wu_gap_norm_m: float = 0.0
    """Divisor of Wu's observed gap; 0: the ring's length (the original trained with 270 on rings of 220-270 m)."""
    n_rings: int = 8
    """Rings of the twin VecEnv stepped together (with the libsumo backend: SUMO processes)."""
    backend: Literal["twin", "libsumo"] = "twin"
    """Training backend: "twin" (NumPy, every setting) or "libsumo" (SUMO rings in SubprocVecEnv)."""
    learning_rate: float = 5e-5
    """PPO learning rate (SB3 ``learning_rate``) when ``lr_schedule`` is empty (paper Table I)."""
    lr_schedule: tuple[tuple[float, float], ...] = ()
    """Learning rate as (timestep, value) knots, linear between them (the original: 1e-4, 5e-5 from 100 k steps);
    empty: ``learning_rate`` throughout."""
    ring_length_range_m: tuple[float, ...] = ()
    """(lo, hi): each training episode draws a whole ring length in [lo, hi] (Wu et al. trained on U{220..270});
    empty: ``ring.length_m``."""

    def __post_init__(self) -> None:
        _check_range(self.ring_length_range_m, "rl.ring_length_range_m")
        for key in ("training_seeds", "validation_episodes"):
            if getattr(self, key) < 1:
                raise ConfigError(f"rl.{key} must be at least 1, got {getattr(self, key)}")

    gamma: float = 0.999
    """PPO's discount factor (SB3 ``gamma``; paper Table I)."""
    gae_lambda: float = 0.97
    """GAE lambda of the advantage estimates (SB3 ``gae_lambda``; paper Table I)."""
    target_kl: float = 0.02
    """KL divergence target (SB3 ``target_kl``; paper Table I)."""
    ent_coef_schedule: tuple[tuple[float, float], ...] = ((0, 0.1), (100_000, 0.02), (500_000, 0.01))
    """Entropy coefficient as (timestep, value) knots: linear between them, the last value after the last."""
    clip_range: float = 0.1
    """PPO's policy clip range (SB3 ``clip_range``; facts §8: RLlib ``clip_param``)."""
    clip_range_vf: float = 20.0
    """Value-function clip range (SB3 ``clip_range_vf``; paper Table I's value function clip)."""
    n_epochs: int = 2
    """SGD passes over each batch (SB3 ``n_epochs``; paper Table I's SGD iterations)."""
    batch_size: int = 128
    """Minibatch size of the SGD epochs."""
    n_steps: int = 4500
    """Steps per environment entry between updates."""
    net_ours: tuple[int, ...] = (64, 32, 16)
    """Hidden layer widths of our leader and follower policies (separate policy and value nets, tanh;
    paper Table I)."""
    net_wu: tuple[int, ...] = (32, 32, 32)
    """Hidden layer widths of the Wu policies, likewise (paper Table I)."""
    timesteps_leader: int = 1_000_000
    """Training timesteps of each leader policy (safety and efficiency, at 5 %)."""
    timesteps_follower: int = 1_000_000
    """Training timesteps of each follower policy (one per leader and penetration above 5 %)."""
    timesteps_wu: int = 1_000_000
    """Training timesteps of each Wu policy (one per penetration)."""
    checkpoint_every: int = 200_000
    """Timesteps between the checkpoints a training run saves (snapshots to look at, never resumed)."""
    workers: int = 1
    """Policies trained at once, each in its own process (followers after their leaders)."""
    training_seeds: int = 1
    """Training seeds per policy (``seed``, ``seed + 1``, ...). Above 1, a sweep: the candidate with the highest
    return on held-out validation episodes is kept, and its provenance says so (:mod:`carl_lib.rl.selection`)."""
    validation_episodes: int = 2
    """Held-out episodes (each on ``n_rings`` twin rings) a sweep scores its candidates on."""
    policy_dir: str = ""
    """Trained policies for evaluation; empty: the pretrained ones shipped (notebooks and the CLI point it at
    notebook 06's policies of the profile when its last run completed)."""
    classifier_path: str = ""
    """The congestion classifier for evaluation; empty: the pretrained one shipped (likewise notebook 05's)."""
    evaluation_actions: Literal["mean", "sample"] = "mean"
    """Evaluation actions of the authors' policies: the Gaussian's mean, or a draw from it (RLlib 0.8 sampled)."""
    free_flow_hold_factor: float = 0.0
    """The original's test-time hold of a CARL leader without followers (facts §2.7): over the first
    ``free_flow_hold_steps`` steps after warm-up, while the classifier says "Free flow", the estimate becomes
    max(estimate, factor x mean speed of the zone's vehicles, the RV included); from the first estimate on, the
    leader's action is 0 whenever its speed is at least the estimate. 0: no hold (the paper describes none); the
    original: 0.80 in the Table era, 0.60 at its last commit."""
    free_flow_hold_steps: int = 300
    """Steps after warm-up over which the hold's estimate is taken (facts §2.7)."""
    platoon_hold_factor: float = 0.0
    """The same hold of a CARL leader ahead of followers (facts §2.8), estimated over the first
    ``platoon_hold_steps`` steps and applied only after them. 0: no hold; the original: 0.70."""
    platoon_hold_steps: int = 200
    """Steps after warm-up over which the platoon leader's estimate is taken (facts §2.8)."""
    hold_safety_leaders: bool = False
    """Hold safety leaders too: the original's notebook enables the hold for efficiency tests only, the code of its
    last commit (FLOW's runs) holds both kinds."""


@dataclass(frozen=True)
class WuPPOConfig:
    """Wu et al.'s own PPO values (facts §2.6), used for the Wu policies when ``own_values`` is true; otherwise Wu
    trains with the ``rl`` section's values, as the paper's Table I lists one set."""

    own_values: bool = False
    """Train the Wu policies with this section's values instead of the ``rl`` section's (the original: true)."""
    learning_rate: float = 5e-5
    """Constant learning rate, no schedule (facts §2.6)."""
    n_epochs: int = 10
    """SGD passes over each batch (facts §2.6: 10 SGD iterations)."""
    clip_range: float = 0.3
    """Policy clip range (facts §2.6)."""
    clip_range_vf: float = 10.0
    """Value-function clip range (facts §2.6)."""
    ent_coef: float = 0.0
    """Entropy coefficient, constant (facts §2.6: no entropy bonus)."""
    batch_size: int = 128
    """Minibatch size of the SGD epochs (facts §2.6)."""
    horizon_steps: int = 6000
    """Agent steps per episode (the 5 % run; 3000 at 20 %, 4500 at 40 and 60 %)."""
    n_rings: int = 20
    """Rings (episodes) per update: 20 rollouts of 6000 steps, the original's 120 000-step batch."""
    ring_length_range_m: tuple[float, ...] = (220.0, 270.0)
    """Each training episode's ring length, drawn whole in [lo, hi] (U{220..270})."""


@dataclass(frozen=True)
class ParityConfig:
    """Training parity (notebook 06): our Wu and efficiency leader at 5 % with the budgets of the authors' evaluated
    checkpoints, beside the authors' own policies."""

    timesteps_wu: int = 6_000_000
    """The authors' Wu 5 % checkpoint 50 (facts §8)."""
    timesteps_efficiency_leader: int = 4_520_000
    """The authors' efficiency leader checkpoint 200 (facts §8)."""
    n_seeds: int = 10
    """Evaluation rollouts per policy (Table II's protocol)."""


@dataclass(frozen=True)
class RolloutConfig:
    """The evaluation protocol and the rollout grid."""

    total_steps: int = 17500
    """Steps per rollout, warm-up included."""
    window_start_step: int = 8000
    """First step of the metric window."""
    window_end_step: int = 11600
    """Step after the last one of the metric window."""
    n_seeds: int = 10
    """Rollouts per method and penetration."""
    methods: tuple[str, ...] = ("idm", "fs", "piws", "bcm", "lacc")
    """Controllers evaluated by the grid (idm is the 100 % HV baseline)."""
    penetrations: tuple[float, ...] = (0.05, 0.2, 0.4, 0.6)
    """RV shares of the fleet; rounded to whole vehicles."""
    workers: int = 2
    """Parallel worker processes of the grid (one SUMO each)."""
    trajectory: Literal["full", "window", "rv_window", "none"] = "full"
    """What trajectory.parquet holds: "full" (every step), "window" (the metric window), "rv_window" (the RVs'
    rows of the metric window: what notebook 07's driving checks read, a fraction of the size) or "none"."""
    backend: Literal["libsumo", "twin"] = "libsumo"
    """Simulator of the rollouts: SUMO through libsumo (the reference) or the NumPy twin (many rings at once)."""
    sumo_check_seeds: int = 1
    """With the twin: the first this many seeds of every method and penetration of a grid also run in SUMO, and
    the run stops, naming the rollout, unless both give the same metrics (each metric's ``twin_tolerance``). 0:
    no check."""

    def __post_init__(self) -> None:
        if not 0 <= self.window_start_step < self.window_end_step <= self.total_steps:
            raise ConfigError(
                "rollout steps must satisfy 0 <= window_start_step < window_end_step <= total_steps, got "
                f"{self.window_start_step}, {self.window_end_step}, {self.total_steps}"
            )
        if self.total_steps > MAX_TOTAL_STEPS:
            raise ConfigError(f"rollout.total_steps must be at most {MAX_TOTAL_STEPS:,}, got {self.total_steps:,}")
        for key in ("n_seeds", "workers"):
            if getattr(self, key) < 1:
                raise ConfigError(f"rollout.{key} must be at least 1, got {getattr(self, key)}")
        if self.sumo_check_seeds < 0:
            raise ConfigError(f"rollout.sumo_check_seeds must be 0 or more, got {self.sumo_check_seeds}")


@dataclass(frozen=True)
class Fig4Config:
    """The long run of Fig. 4: RL RVs at 5 % under 30 minutes of perturbations."""

    warmup_steps: int = 4000
    """Steps of IDM driving before the RVs switch on (paper: 400 s of warm-up; facts §1)."""
    total_steps: int = 36000
    """Steps per rollout, warm-up included (facts §1: warm-up 4000 + horizon 32000)."""
    perturbation_start_step: int = 10000
    """First step of the perturbations and of the metric window (paper: 1000 s)."""
    perturbation_end_step: int = 28000
    """Step after the last one of the perturbations and of the metric window (paper: 2800 s)."""
    n_seeds: int = 10
    """Rollouts per method (paper: 10)."""
    stable_std_mps: float = 0.2
    """Traffic counts as stabilised once the speed spread across vehicles stays below this ..."""
    stable_hold_steps: int = 100
    """... for this many steps."""

    def __post_init__(self) -> None:
        if self.total_steps > MAX_TOTAL_STEPS:
            raise ConfigError(f"fig4.total_steps must be at most {MAX_TOTAL_STEPS:,}, got {self.total_steps:,}")


@dataclass(frozen=True)
class AttributionConfig:
    """Notebook 07's attribution: each paper-vs-code switch towards another profile, one at a time."""

    towards: str = "original"
    """The profile whose values the switches take."""
    methods: tuple[str, ...] = ("idm", "fs", "piws", "bcm", "lacc")
    """Rows run again under each switch (a switch runs only those it can move; RL policies stay as
    trained)."""
    penetrations: tuple[float, ...] = (0.2,)
    """RV shares of the rows run again (facts §10: 20 %)."""
    n_seeds: int = 2
    """Rollouts per row and switch, seeds 0 .. n_seeds - 1, those of the unswitched rows (facts §10: 2)."""


@dataclass(frozen=True)
class SweepConfig:
    """Notebook 08, beyond the paper: penetration x density for the classical RVs and the RL policies."""

    penetrations: tuple[float, ...] = (0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
    """RV shares swept (0: the IDM ring, the reference of every density)."""
    densities_veh_per_km: tuple[float, ...] = (70.0, 85.0, 100.0)
    """Densities, set by the ring's length with the profile's vehicle count."""
    methods: tuple[str, ...] = ("fs", "piws", "bcm", "lacc")
    """Classical RVs run at every positive penetration swept."""
    rl_methods: tuple[str, ...] = ()
    """RL methods (by their registered names; none unless the profile names them), run only at the penetrations
    they were trained for (``rollout.penetrations``)."""
    n_seeds: int = 5
    """Rollouts per method, penetration and density."""
    backend: Literal["libsumo", "twin"] = "twin"
    """Simulator of the sweep's rollouts, in place of ``rollout.backend``: SUMO through libsumo or the
    NumPy twin."""
    stable_fraction: float = 0.5
    """A ring counts as stabilised when its wave amplitude (the across-vehicle speed standard deviation, averaged
    over the metric window) is at most this fraction of the IDM ring's at the same density ..."""
    moving_fraction: float = 0.5
    """... and its mean speed at least this fraction of the IDM ring's (a ring standing still has no waves)."""


@dataclass(frozen=True)
class MetricsConfig:
    """Safety and efficiency metrics."""

    drac_gap_factor: float = 1.0
    """DRAC = v_rel^2 / (factor * gap): 1 as the original code, 2 as the textbook."""
    baseline_safety_scope: Literal["all", "first"] = "all"
    """Vehicles of the 100 % HV baseline's TTC and DRAC: "all" (paper) or "first" (original)."""
    petrol_density_g_per_l: float = 737.0
    """Converts SUMO's fuel mass (mg/s) to volume."""


@dataclass(frozen=True)
class CongestionConfig:
    """The congestion-stage classifier: zone layout, labelling rule, data collection and training."""

    zone_m: float = 55.0
    """Sensing zone ahead of the RV."""
    max_rows: int = 10
    """Rows of the zone input: the RV and up to max_rows - 1 vehicles ahead."""
    speed_scale_mps: float = 10.0
    """Speeds in the input are divided by this."""
    leaving_ratio: float = 1.05
    """Leaving: every spacing times this is below the next one downstream."""
    forming_ratio: float = 1.1
    """Forming: some spacing exceeds this times the next one downstream."""
    reference_spacing_m: float = 6.8
    """Reference spacing g of the free-flow and congested tests."""
    free_flow_factor: float = 1.45
    """Free flow: every spacing >= this times g."""
    congested_factor: float = 1.2
    """Congested: every spacing <= this times g."""
    ring_lengths_m: tuple[float, ...] = (166.0, 180.0, 196.0, 214.0, 235.0, 258.0, 284.0, 314.0)
    """Rings of the data collection (22 vehicles: 133 down to 70 veh/km)."""
    runs_per_length: int = 10
    """Seeded runs per ring length."""
    test_runs_per_length: int = 3
    """Further runs per ring length, of seeds the training never sees: the held-out test set, balanced like the
    training data, on which no epoch is chosen."""
    steps_per_run: int = 3500
    """Steps recorded per run, from the start at rest."""
    brake_windows_steps: tuple = ((2900, 3000), (3400, 3500))
    """Step ranges in which the observing RV brakes at brake_mps2, for variety (the original's trick)."""
    brake_mps2: float = -1.0
    """Acceleration of the observing RV in the brake windows."""
    offset_steps: int = 10
    """The target is the label this many steps ahead."""
    hidden: tuple[int, ...] = (32, 16, 16)
    """Hidden layer widths of the MLP."""
    batch_size: int = 32
    """Minibatch size of the classifier's training (paper Table I)."""
    learning_rate: float = 0.01
    """Adam learning rate of the cross-entropy training (paper Table I)."""
    epochs: int = 50
    """Training epochs; the weights of the epoch with the lowest validation loss are kept (paper Table I)."""
    val_fraction: float = 0.15
    """Stratified share of the balanced dataset held out for validation."""
    workers: int = 2
    """Parallel processes of the data collection."""
    tsne_per_class: int = 300
    """Samples per class in the t-SNE figure (stratified, so that all six classes show)."""


@dataclass(frozen=True)
class I24Config:
    """The I-24 MOTION car-following filter and its synthetic stand-in day."""

    day_file: str = ""
    """Path of a real day file; empty: generate the synthetic stand-in."""
    source: str = "i24_motion"
    """What kind of file ``day_file`` is: a registered trajectory source (:mod:`carl_lib.i24.sources`)."""
    mode: Literal["corrected", "carl_compat"] = "corrected"
    """"corrected" (physics: leader ahead, speeds along travel) or "carl_compat" (the original notebook)."""
    speed_limit_mps: float = 31.29
    """70 mph."""
    min_speed_fraction: float = 0.1
    """Keep samples whose speed exceeds this share of the speed limit."""
    max_headway_m: float = 124.0
    """Keep samples with a space headway below this (4 s at the speed limit)."""
    min_follow_s: float = 5.0
    """Same leader and lane for at least this long."""
    ego_classes: tuple[int, ...] = (0, 1)
    """Coarse classes of the following car (sedan, midsize); leaders may be any vehicle."""
    lane_edges_ft: tuple[float, ...] = (12.0, 24.0, 36.0, 48.0, 60.0)
    """Lane bands in |y| (feet), leftmost lane first."""
    smoothing_window_s: float = 1.0
    """Savitzky-Golay window for speed and acceleration."""
    smoothing_order: int = 3
    """Polynomial order of the Savitzky-Golay fit."""
    bucket_s: float = 120.0
    """The day is matched in time buckets of this length, so memory does not grow with the file."""
    chunk_points: int = 2_000_000
    """Points per scratch chunk of the first stage (memory is about 80 bytes a point)."""
    synthetic_minutes: float = 10.0
    """Length of the synthetic stand-in day."""
    synthetic_seed: int = 0
    """Seed of the synthetic stand-in day's simulation."""


@dataclass(frozen=True)
class AuthorsConfig:
    """The original authors' trained models in our ring (the RL methods registered with ``authors_of``)."""

    models_dir: str = ""
    """Their converted models; empty: the copies shipped in ``carl_lib/pretrained/authors``."""
    zone_m: float = 50.0
    """Zone of their classifier's input and of the leader's "zone holds only the RV" test."""
    wu_gap_norm_m: float = 260.0
    """Divisor of Wu's observed distance (260 at test; their training used 270)."""
    condition_seeds: int = 3
    """Rollouts per condition of the safety-leader table (notebook 07)."""
    platoon_leader: Literal["as_alone", "trained_agent"] = "as_alone"
    """Their leader ahead of followers (20-60 %) as their 5 % environment observes it (classifier on ``zone_m``,
    -1 entries when the zone holds only the RV), or as their platoon code did (facts §2.8, its
    ``TrainedAgentController``): classifier and hold on a 55 m zone, no -1 entries."""
    leader_obs_order: Literal["code", "paper"] = "code"
    """Their leader's observation as their code built it, [v, dv, dp], or as the paper writes it, [v, dp, dv]
    (only to see what the misreading does)."""


@dataclass(frozen=True)
class HistogramConfig:
    """Fig. 1 bottom: accelerations of IDM rings beside the real (or stand-in) ones (notebook 02)."""

    densities_veh_per_km: tuple[float, ...] = (70.0, 90.0, 110.0, 130.0, 150.0)
    """IDM rings of 22 vehicles at these densities."""
    window_steps: tuple[int, int] = (800, 1600)
    """Steps whose accelerations enter the IDM histogram (80-160 s, as the original)."""
    seeds: int = 2
    """Rings per density."""


FREE_FLOW_HOLD_KEYS = (
    "free_flow_hold_factor",
    "free_flow_hold_steps",
    "platoon_hold_factor",
    "platoon_hold_steps",
    "hold_safety_leaders",
)
"""The ``rl`` keys of the original's test-time free-flow hold (facts §2.7, §2.8)."""
SUMO_CAP_KEYS = ("model", "accel_mps2", "tau_s", "wu_rv_min_gap_m")
"""The ``failsafe`` keys of SUMO's IDM as the speed cap (facts §1)."""

KEYS_ADDED_LATER: dict[str, tuple[str, ...]] = {
    "rv": ("wu_placement", "warmup_driver"),
    "failsafe": SUMO_CAP_KEYS,
    "perturbation": ("frequency_multiplier",),
    "authors": ("platoon_leader",),
    "i24": ("source",),
    "rl": FREE_FLOW_HOLD_KEYS,
}
"""Keys that joined sections after policies and rollouts were made with them; each one's default is the behaviour
from before it existed."""
