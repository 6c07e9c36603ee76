# The original at its repository's last commit (facts: "HEAD"), where it differs from the Table era of
# params/original.yaml: the set-up of FLOW's own runs of the authors' policies (../shared/data/flow_reference),
# so that the two compare one to one. Its humans take the authors' own behavioural-cloning model at close headway,
# as FLOW's did, so a rollout of it needs no notebook 03 run. Keys not given here come from params/original.yaml.
profile: original_head
config:
  base: original
  perturbation:
    frequency_multiplier: 5    # facts §3: network_scaler = 5 since 2024-05-22, 50-145 perturbations per run (the
                               # original's loop halts early in some runs, about 83 start on average; here all do)
    bc_model_path: carl_lib/pretrained/authors/bc_model.npz   # facts §6: their model, converted
  authors:
    zone_m: 55.0               # facts §2.7: LOCAL_ZONE 55 at the last commit (50 in the Table era)
  rl:
    policy_dir: carl_lib/pretrained/original   # the original profile's twelve: this profile trains exactly what
                               # it trains (the differences below act at test only; tests/test_parity.py)
    free_flow_hold_factor: 0.6   # facts §2.7: 0.60 at the last commit
    hold_safety_leaders: true  # facts §2.7, §2.8: the last commit's code held both kinds (FLOW's runs)
