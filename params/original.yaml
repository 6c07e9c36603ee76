# What the original authors' code ran, where it differs from the paper ("facts §N": params/paper_vs_code.md, §N).
# Keys not given here come from params/paper.yaml. Run lengths and seeds are the paper profile's; the training
# budgets are at least those of the authors' evaluated checkpoints (facts §8), about 110 M steps for the twelve
# policies. The ring is FLOW's as its own runs show it (../shared/data/flow_reference): an even start, SUMO's IDM
# capping every command (speed mode 25) and driving the RL RVs in warm-up, the efficiency leaders' free-flow hold
# at test (the original's notebook: efficiency tests only).
# Wu's RVs above 5 % are dispersed among the humans as the original placed them. Not covered: SUMO's IDM driving
# every vehicle on FLOW's 0.1 m junction lanes (this ring has none).
profile: original
config:
  base: paper
  ring:
    bunching_m: 0.0            # facts §1: the RL envs' reset asks for bunching 50, but FLOW keeps the even start it
                               # was built with (x0 = 0, 11.82, ..., 248.18 m in FLOW's runs)
  rv:
    accel_bound_mps2: 1.0      # facts §1, §2: every RV action clipped to [-1, 1]
    warmup_driver: sumo_idm    # facts §1: SUMO's IDM drove the RLController RVs in warm-up
    wu_placement: dispersed    # facts §1: Wu's RVs among blocks of humans above 5 % (the paper: a platoon)
  failsafe:
    model: sumo_idm            # facts §1: speed mode 25 over vTypes with carFollowModel IDM (accel 2.6, decel 4.5,
                               # tau 1): SUMO's IDM speed capped every commanded speed
    wu_rv_min_gap_m: 2.5       # facts §1: Wu's RVs kept SUMO's default minGap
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
    rl_intensity_range_mps2: [-3.0, -1.0]   # facts §3: RL runs braked only, U(-3, -1)
    duration_mode_trend: positive   # facts §3: larger |a|, longer modal duration
    end_step: 11000            # facts §1 "Timing": perturbations over steps [8000, 11000]
  authors:
    platoon_leader: trained_agent   # facts §2.8: their leader ahead of followers saw a 55 m zone and no -1 entries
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
    free_flow_hold_factor: 0.8   # facts §2.7: the Table era's hold of the leader at test (0.60 at the last commit)
    platoon_hold_factor: 0.7   # facts §2.8: the hold of a leader ahead of followers at test
    lr_schedule: [[0, 0.0001], [100000, 0.00005]]   # facts §8: the paper gives 5e-5 only
    wu_gap_norm_m: 270.0       # facts §2.6: Wu's gap / 270 (ring_length[1]) in training
    timesteps_leader: 7560000  # facts §8: at least the evaluated checkpoints (safety 7.56 M, efficiency 4.52 M)
    timesteps_follower: 9000000   # facts §8: followers 2.7-9.0 M
    timesteps_wu: 10440000     # facts §8: Wu 6.0-10.4 M
  wu_ppo:
    own_values: true           # facts §2.6: Wu trained with its own PPO values, rings of U{220..270} m
  attribution:
    towards: paper             # from the original's choices, one paper value at a time
