# The paper's scale. Every number names its source: "paper §X" is the paper's text, "facts §X" what the original
# code ran (params/paper_vs_code.md, section X).
# Where the two disagree, the paper is the default and the key names the alternative.
profile: paper
config:
  seed: 0                      # base seed; rollout k uses seed + k
  ring:
    length_m: 260.0            # paper §Experiments, Table II caption ("Ring L = 260"); facts §1
    n_vehicles: 22             # paper §Experiments
    speed_limit_mps: 30.0      # paper Table I
    step_s: 0.1                # paper Table I
    vehicle_length_m: 5.0      # facts §1 (SUMO default length, FLOW's VEHICLE_LENGTH)
    initial_speed_mps: 0.0     # paper Table I
    warmup_steps: 2500         # paper Table I; RVs drive as IDM until then (facts §2.1)
    bunching_m: 0.0            # the paper gives no initial placement: evenly spaced (facts §1: RL runs used 50)
    bunching_scope: all        # all | rl (the original bunched RL runs only)
  idm:                         # paper §Data processing and IDM; facts §2.1
    a: 1.0
    b: 1.5
    T: 1.0
    delta: 4.0
    s0: 2.0
    v0: 30.0
    noise_sigma: 0.2           # facts §2 (FLOW noise: a += sqrt(dt) * N(0, sigma))
  rv:
    accel_bound_mps2: 3.0      # paper §RL-based RVs ([-3, 3]); the original code clipped to 1.0 (facts §2)
  failsafe:                    # facts §1: the original drove every vehicle with SUMO speed mode 25 (safe speed
    scope: all                 # regarded) and vType decel 4.5; here a safe-speed cap in Python stands in for it
    decel_mps2: 4.5            # (all | hv | none). The paper is silent.
    min_gap_m: 0.1             # facts §1: minGap 0.1 for HVs and classic RVs at test
  follower_stopper:            # facts §2.2 (paper §Heuristic-based RVs gives the formula only)
    dx0_m: [4.5, 5.25, 6.0]
    d_mps2: [1.5, 1.0, 0.5]
    desired_speed_mps: 4.55    # facts §2.2: U at L = 260
    third_branch_uses_ego_speed: false   # paper: v (leader speed); the original used the ego speed
  piws:                        # facts §2.3
    history_steps: 379
    v_catch_mps: 1.0
    g_lower_m: 7.0
    g_upper_m: 30.0
    gamma_m: 2.0
    max_accel_mps2: 2.6
  bcm:                         # paper §Model-based RVs (k_d = k_v = k_c = 1); facts §2.4
    k_d: 1.0
    k_v: 1.0
    k_c: 1.0
    desired_speed_mps: 4.55    # facts §2.4
  lacc:                        # paper §Model-based RVs; the original ran k1 0.4, k2 0.7, h 1.4 (facts §2.5)
    k1: 0.3
    k2: 0.4
    h_s: 1.0
    tau_s: 0.1
    command_delay_steps: 1     # paper: a_t uses a_cmd at t-1; the original used the current command (0)
  perturbation:                # paper §Perturbations via imitation learning and sampling; facts §3
    frequency_scope: per_hv    # paper: per HV per 6 min; the original: one shared total ("shared_total")
    frequency_range: [10, 30]  # paper; the original drew 10-29 in all (facts §3)
    frequency_period_s: 360.0  # paper ("for every 6 minutes")
    intensity_range_mps2: [-3.0, 3.0]   # paper; the original used |a| in [1, 3] (classic) or [-3, -1] (RL)
    intensity_min_abs_mps2: 0.0         # the original: 1.0 (facts §3)
    rl_intensity_range_mps2: []   # empty: RL runs take the same (paper); facts §3: the original braked only
    close_headway_m: 5.0       # paper: BC model at headway <= 5 m, sampling above
    bc_model_path: ""          # set by notebook 07 from notebook 03's artifact when it exists
    data_ranges: real_only     # notebook 04's tau / frequency ranges apply only when measured on real I-24 data
    tau_min_s: 0.1             # facts §3 (notebook 04 derives them from data)
    tau_max_s: 2.5             # facts §3
    duration_mode_trend: negative       # paper: higher intensity, shorter mode; the original: "positive"
    start_step: 8000           # facts §1 "Timing"
    end_step: 11600            # paper: six minutes of perturbations; the original stopped at 11000
  rollout:                     # facts §1 "Timing"
    total_steps: 17500         # warm-up 2500 + horizon 15000
    window_start_step: 8000    # metric window, 6 min
    window_end_step: 11600
    n_seeds: 10                # paper Table II caption ("10 random rollouts")
    methods: [idm, fs, piws, bcm, lacc, wu, ours_safety, ours_efficiency, wu_authors, ours_authors_safety,
              ours_authors_efficiency]  # *_authors: the original authors' own trained policies
    penetrations: [0.05, 0.2, 0.4, 0.6]   # paper §Experiments
    workers: 2
    trajectory: rv_window      # full | window | rv_window | none: the RVs' rows of the metric window (what the
                               # driving checks read; `full` for every vehicle and step, about 10 GB more)
    backend: twin              # Table II and Fig. 4 on the NumPy twin (many rings per process, SUMO's rollouts bit
    sumo_check_seeds: 1        # for bit); seed 0 of every method and penetration also runs in SUMO, the standing
                               # check: the run stops, naming the cell, unless both give the same metrics
  metrics:                     # paper §Experiments; facts §4
    drac_gap_factor: 1.0       # the original: v_rel^2 / gap; the textbook DRAC divides by 2 * gap
    baseline_safety_scope: all # paper: worst case over all vehicles for IDM*; the original used one vehicle ("first")
    petrol_density_g_per_l: 737.0       # facts §4
  congestion:                  # paper §Congestion Classifier and Table I; facts §5
    zone_m: 55.0               # paper (the original's training data used 50)
    max_rows: 10               # facts §5: a 10 x 2 input
    speed_scale_mps: 10.0      # facts §5
    leaving_ratio: 1.05        # facts §5, labelling rule
    forming_ratio: 1.1
    reference_spacing_m: 6.8
    free_flow_factor: 1.45
    congested_factor: 1.2
    ring_lengths_m: [166.0, 180.0, 196.0, 214.0, 235.0, 258.0, 284.0, 314.0]   # paper: 70-133 veh/km
    runs_per_length: 10        # the original: 100
    test_runs_per_length: 3    # not in the paper (it reports validation accuracy): held-out rings for a test set
    steps_per_run: 3500        # facts §5
    brake_windows_steps: [[2900, 3000], [3400, 3500]]   # facts §5 (the RV forced to -1 m/s^2)
    brake_mps2: -1.0
    offset_steps: 10           # paper
    hidden: [32, 16, 16]       # paper Table I (the original ran 32, 16)
    batch_size: 32             # paper Table I
    learning_rate: 0.01        # paper Table I
    epochs: 50                 # paper Table I
    val_fraction: 0.15         # facts §5
    workers: 2
    tsne_per_class: 300        # the original plotted its first 10,000 rows, all one class
  i24:                         # paper §Data processing; i24_motion.md; facts §7
    day_file: ""               # path of a real I-24 MOTION day file; empty: the SYNTHETIC stand-in
    mode: corrected            # corrected | carl_compat (the original notebook's pipeline)
    speed_limit_mps: 31.29     # 70 mph (facts §7)
    min_speed_fraction: 0.1    # paper: speed > 10 % of the speed limit
    max_headway_m: 124.0       # paper: 4 s rule at the speed limit
    min_follow_s: 5.0          # paper: same leader and lane >= 5 s
    ego_classes: [0, 1]        # sedan, midsize (facts §7)
    lane_edges_ft: [12.0, 24.0, 36.0, 48.0, 60.0]   # i24_motion.md §1.3 (VT_tools bands)
    smoothing_window_s: 1.0    # Savitzky-Golay fit of position (i24_motion.md §5: differences need smoothing)
    smoothing_order: 3
    bucket_s: 120.0
    chunk_points: 2000000
    synthetic_minutes: 20.0
    synthetic_seed: 0
  imitation:                   # paper §Perturbations via imitation learning and sampling; facts §6
    training_headway_m: 10.0   # facts §6: the original kept headway <= 10 m
    deployed: close            # close | all
    target_clip_mps2: 10.0     # facts §6
    epochs: 400                # facts §6
    learning_rate: 0.001       # facts §6
    weight_decay: 0.00001      # facts §6
    batch_size: 128            # facts §6
    dropout: 0.1               # facts §6
    val_fraction: 0.15         # facts §6
    max_training_samples: 200000
  events:                      # notebook 04: acceleration events of the samples
    threshold_mps2: 0.5        # ours: the paper does not define its acceleration events
    merge_gap_s: 0.2
    min_following_s: 60.0
    quantiles: [0.05, 0.95]    # ours: "minimum and maximum observed", made robust to single outliers
  histogram:                   # notebook 02: Fig. 1 bottom
    densities_veh_per_km: [70.0, 90.0, 110.0, 130.0, 150.0]   # paper Fig. 1: [70, 150] veh/km
    window_steps: [800, 1600]  # facts §7: IDM accelerations for 80 <= t <= 160 s
    seeds: 4
  rl:                          # paper §RL-based Robot Vehicles, Table I; facts §2.6-2.8
    horizon_steps: 4500        # paper Table I
    speed_norm_mps: 15.0       # facts §2.7
    position_norm_m: 260.0     # facts §2.7
    follower_speed_norm_mps: 10.0   # facts §2.8
    efficiency_speed: own      # paper: 0.75 v_t of the RV; the original: mean speed of all vehicles ("mean")
    efficiency_speed_weight: 0.75   # paper (original 1.0)
    efficiency_accel_weight: 2.0    # paper
    lambda1: -10.0             # paper
    lambda2: -10.0             # paper
    safety_speed_weight: 0.15  # paper (original 0.2)
    safety_accel_weight: 4.0   # paper
    lambda3: -5.0              # paper
    safety_forming_needs_nonneg_accel: false   # the original: true
    lambda4: -2.0              # paper
    lambda5: 4.0               # paper (the original: -4 |dv|)
    lambda6: -4.0              # paper
    lambda7: 10.0              # paper
    follower_abs_relative_speed: false
    reward_accel: action       # paper: R(s_t, a_t), a_t the action (clipped to the bound)
    wu_speed_weight: 0.2       # facts §2.6
    wu_accel_weight: 4.0       # facts §2.6
    n_rings: 8                 # twin rings per VecEnv
    backend: twin              # twin | libsumo (SUMO SubprocVecEnv, for the one-agent settings only)
    learning_rate: 0.00005     # paper Table I (the original: 1e-4 falling to 5e-5)
    gamma: 0.999               # paper Table I
    gae_lambda: 0.97           # paper Table I
    target_kl: 0.02            # paper Table I
    ent_coef_schedule: [[0, 0.1], [100000, 0.02], [500000, 0.01]]   # paper Table I: 0.1 -> 0.01; when it
                               # falls is the original's schedule (facts §8), the paper does not say
    clip_range: 0.1            # facts §8 (clip_param)
    clip_range_vf: 20.0        # paper Table I
    n_epochs: 2                # paper Table I (SGD iterations)
    batch_size: 128            # facts §8 (sgd_minibatch_size)
    n_steps: 4500              # one episode per entry between updates (facts §8: horizon 4500)
    net_ours: [64, 32, 16]     # paper Table I
    net_wu: [32, 32, 32]       # paper Table I
    timesteps_leader: 4000000  # ours (the original's evaluated checkpoints: 4.5-7.6 M with RLlib, facts §8)
    timesteps_follower: 2000000
    timesteps_wu: 2000000
    checkpoint_every: 500000
    workers: 2                 # policies trained at once (2 cores)
    training_seeds: 1          # ours: training seeds per policy; above 1 the best on held-out episodes is kept
    validation_episodes: 2     # ours: held-out episodes (n_rings twin rings each) scoring a sweep's candidates
    policy_dir: ""
    classifier_path: ""
    evaluation_actions: mean   # mean | sample: the authors' policies' actions (RLlib 0.8 sampled; facts §2)
  authors:                     # the original authors' trained models (carl_lib/pretrained/authors, MIT licence)
    models_dir: ""             # empty: the converted copies shipped with the suite
    zone_m: 50.0               # facts §5: their classifier was trained on Z = 50 m inputs
    wu_gap_norm_m: 260.0       # facts §2.6: Wu's distance divisor at test (270 in training)
    leader_obs_order: code     # code: [v, dv, dp] as they ran it (facts §2.7); paper: [v, dp, dv] as it is written
    condition_seeds: 3         # notebook 07: rollouts per condition of the safety-leader table
  attribution:                 # notebook 07: each paper-vs-code switch towards the original's value, one at a time
    towards: original
    methods: [idm, fs, piws, bcm, lacc, wu, ours_safety, ours_efficiency, wu_authors, ours_authors_safety,
              ours_authors_efficiency]   # RL rows: evaluation switches only (their policies stay)
    penetrations: [0.2]
    n_seeds: 2
  sweep:                        # notebook 08, beyond the paper: penetration x density
    penetrations: [0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0]   # the paper's four included
    densities_veh_per_km: [70.0, 85.0, 100.0]   # 22 vehicles on 314.3, 258.8 and 220 m (the paper: 260 m)
    methods: [fs, piws, bcm, lacc]
    rl_methods: [wu, ours_efficiency, ours_safety]   # at the penetrations they were trained for
    n_seeds: 5
    backend: twin              # many rings per process; SUMO is the reference (README: Evaluation backend)
    stable_fraction: 0.5       # stabilised: wave amplitude at most half the IDM ring's ...
    moving_fraction: 0.5       # ... with at least half its mean speed
  fig4:                         # paper Fig. 4 and §Experiments; facts §9 ("Long term velocity plot")
    warmup_steps: 4000         # paper: 400 s of IDM warm-up
    total_steps: 36000
    perturbation_start_step: 10000   # paper: perturbations from 1000 s to 2800 s
    perturbation_end_step: 28000
    n_seeds: 10                # paper: 10 rollouts
    stable_std_mps: 0.2        # facts §4 (time to stabilise: std <= 0.2 for the next 100 steps)
    stable_hold_steps: 100
