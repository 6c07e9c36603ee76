# What the original authors' code ran, where it differs from the paper (shared/reference/carl_facts.md, "facts §N").
# Keys not given here come from params/paper.yaml. Run lengths, seeds and the training budget are the paper
# profile's, so the two profiles differ only in the model choices below (README, "Where the paper and the original
# code disagree"). Not covered: the original braked only (U[-3, -1]) when perturbing RL runs and used |a| in [1, 3]
# for classic ones; one perturbation section drives every method here, so all take the classic one.
profile: original
config:
  base: paper
  rv:
    accel_bound_mps2: 1.0      # facts §2: every RV action clipped to [-1, 1]
  follower_stopper:
    third_branch_uses_ego_speed: true   # facts §2.2
  lacc:
    k1: 0.4                    # facts §2.5 (ring/Config/lacc_config.py)
    k2: 0.7
    h_s: 1.4
    command_delay_steps: 0     # facts §2.5: a = u, no lag
  perturbation:
    frequency_scope: shared_total   # facts §3: one count for all HVs
    frequency_range: [10, 29]  # facts §3: randint(10, 30) at s = 1 (Table era)
    frequency_period_s: 300.0  # facts §3: the count is the total over the whole (5-min) window
    intensity_min_abs_mps2: 1.0     # facts §3: U(-3, 3) redrawn inside (-1, 1)
    duration_mode_trend: positive   # facts §3: larger |a|, longer modal duration
    end_step: 11000            # facts §1 "Timing": perturbations over steps [8000, 11000]
  metrics:
    baseline_safety_scope: first    # facts §4: IDM*'s TTC and DRAC from one vehicle
  congestion:
    hidden: [32, 16]           # facts §5: TSE_Net
  rl:
    efficiency_speed: mean     # facts §2.7: mean speed of all 22
    efficiency_speed_weight: 1.0
    safety_speed_weight: 0.2   # facts §2.7 (the safety variant)
    safety_forming_needs_nonneg_accel: true
    follower_abs_relative_speed: true   # facts §2.8: -4 |v_leader - v_self|
