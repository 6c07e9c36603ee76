# Minutes-long version of the paper profile, for CI and quick checks: the same models with shorter runs and
# fewer seeds. Keys not given here come from params/paper.yaml, where every number names its source.
profile: smoke
config:
  base: paper
  ring:
    warmup_steps: 500          # paper: 2500
  perturbation:
    start_step: 1400           # one minute of perturbations (paper: 8000-11600)
    end_step: 2000
  rollout:
    total_steps: 2600          # paper: 17500
    window_start_step: 1400    # one-minute metric window (paper: 8000-11600)
    window_end_step: 2000
    n_seeds: 2                 # paper: 10
    trajectory: rv_window      # the RVs' rows of the metric window (as the paper profile)
  congestion:
    runs_per_length: 1         # paper: 10
    test_runs_per_length: 1    # paper: 3
    steps_per_run: 2500        # paper: 3500
    brake_windows_steps: [[1900, 2000], [2400, 2500]]
    epochs: 3                  # paper: 50
    tsne_per_class: 40
  i24:
    synthetic_minutes: 1.0     # paper profile: 20
  histogram:
    seeds: 1                   # paper: 4
  imitation:
    epochs: 5                  # paper: 400
    max_training_samples: 20000
  events:
    min_following_s: 10.0      # the smoke day is one minute long (paper: 60)
  rl:
    horizon_steps: 300         # paper: 4500
    n_rings: 2
    n_steps: 128
    batch_size: 64
    timesteps_leader: 1024     # paper profile: millions
    timesteps_follower: 1024
    timesteps_wu: 1024
    checkpoint_every: 512
  authors:
    condition_seeds: 1
  attribution:
    methods: [idm, fs, lacc]
    n_seeds: 1
  sweep:
    penetrations: [0.0, 0.2, 0.6, 1.0]   # paper profile: ten values
    densities_veh_per_km: [70.0, 100.0]
    rl_methods: [wu, ours_efficiency]
    n_seeds: 1
  parity:
    timesteps_wu: 1024
    timesteps_efficiency_leader: 1024
    n_seeds: 1
  wu_ppo:
    horizon_steps: 300
    n_rings: 2
  fig4:
    warmup_steps: 500
    total_steps: 2600
    perturbation_start_step: 1400
    perturbation_end_step: 2200
    n_seeds: 2
