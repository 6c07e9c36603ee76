# The paper's reported numbers (shared/paper/carl_paper.tex), for side-by-side comparison only; nothing is
# computed from them. Table II: mean and std over rollouts at ring length 260 m. Row order 5/20/40/60 % is
# inferred from the text (facts §9). "ours" merges the safety RV (TTC, DRAC) and the efficiency RV (FE,
# throughput), as the paper's table does.
table2:
  idm:  {0.0:  {ttc_s: [1.82, 0.23], drac_mps2: [1.62, 0.56], fuel_economy_mpg: [7.63, 0.23], throughput_vph: [988, 9.80]}}
  fs:
    0.05: {ttc_s: [3.99, 0.77], drac_mps2: [0.89, 0.27], fuel_economy_mpg: [12.34, 0.54], throughput_vph: [1283, 42.44]}
    0.2:  {ttc_s: [4.22, 0.55], drac_mps2: [0.74, 0.26], fuel_economy_mpg: [12.08, 0.61], throughput_vph: [1344, 29.39]}
    0.4:  {ttc_s: [3.53, 1.30], drac_mps2: [1.02, 0.60], fuel_economy_mpg: [11.55, 0.56], throughput_vph: [1323, 69.43]}
    0.6:  {ttc_s: [2.39, 0.64], drac_mps2: [1.00, 0.05], fuel_economy_mpg: [9.99, 0.55], throughput_vph: [1124, 170.60]}
  piws:
    0.05: {ttc_s: [1.95, 1.57], drac_mps2: [1.89, 0.88], fuel_economy_mpg: [12.99, 0.57], throughput_vph: [1343, 62.62]}
    0.2:  {ttc_s: [1.71, 0.18], drac_mps2: [1.48, 0.42], fuel_economy_mpg: [11.76, 0.51], throughput_vph: [1328, 51.73]}
    0.4:  {ttc_s: [1.58, 0.16], drac_mps2: [1.89, 0.32], fuel_economy_mpg: [11.09, 0.54], throughput_vph: [1294, 65.91]}
    0.6:  {ttc_s: [1.59, 0.30], drac_mps2: [1.94, 0.53], fuel_economy_mpg: [10.70, 0.54], throughput_vph: [1264, 44.99]}
  bcm:
    0.05: {ttc_s: [1.03, 0.00], drac_mps2: [2.82, 0.10], fuel_economy_mpg: [8.17, 0.19], throughput_vph: [1023, 14.87]}
    0.2:  {ttc_s: [2.21, 1.40], drac_mps2: [0.75, 0.30], fuel_economy_mpg: [13.19, 0.36], throughput_vph: [1392, 18.87]}
    0.4:  {ttc_s: [4.35, 6.61], drac_mps2: [0.70, 0.36], fuel_economy_mpg: [11.96, 0.42], throughput_vph: [1400, 10.95]}
    0.6:  {ttc_s: [2.29, 1.12], drac_mps2: [0.97, 0.67], fuel_economy_mpg: [11.79, 0.49], throughput_vph: [1393, 6.40]}
  lacc:
    0.05: {ttc_s: [1.09, 0.01], drac_mps2: [1.42, 0.03], fuel_economy_mpg: [8.01, 0.12], throughput_vph: [1031, 15.13]}
    0.2:  {ttc_s: [1.08, 0.04], drac_mps2: [1.73, 0.09], fuel_economy_mpg: [9.42, 0.32], throughput_vph: [1166, 20.59]}
    0.4:  {ttc_s: [3.14, 2.34], drac_mps2: [0.90, 0.74], fuel_economy_mpg: [14.39, 0.40], throughput_vph: [1426, 30.07]}
    0.6:  {ttc_s: [2.55, 1.26], drac_mps2: [1.47, 1.42], fuel_economy_mpg: [13.91, 0.55], throughput_vph: [1448, 9.80]}
  wu:
    0.05: {ttc_s: [2.39, 0.42], drac_mps2: [1.23, 0.39], fuel_economy_mpg: [9.92, 0.66], throughput_vph: [1048, 82.19]}
    0.2:  {ttc_s: [2.24, 0.3], drac_mps2: [1.27, 0.24], fuel_economy_mpg: [6.41, 0.17], throughput_vph: [791, 62.52]}
    0.4:  {ttc_s: [2.18, 0.43], drac_mps2: [1.27, 0.40], fuel_economy_mpg: [3.66, 0.16], throughput_vph: [456, 244.71]}
    0.6:  {ttc_s: [2.83, 1.46], drac_mps2: [1.17, 0.42], fuel_economy_mpg: [4.41, 0.10], throughput_vph: [556, 240.38]}
  ours:
    0.05: {ttc_s: [7.95, 2.29], drac_mps2: [0.36, 0.10], fuel_economy_mpg: [12.8, 0.72], throughput_vph: [1242, 51.34]}
    0.2:  {ttc_s: [5.84, 2.96], drac_mps2: [0.59, 0.28], fuel_economy_mpg: [12.87, 0.64], throughput_vph: [1336, 60.03]}
    0.4:  {ttc_s: [4.22, 2.08], drac_mps2: [0.89, 0.52], fuel_economy_mpg: [14.06, 0.45], throughput_vph: [1430, 75.63]}
    0.6:  {ttc_s: [6.58, 2.47], drac_mps2: [0.57, 0.27], fuel_economy_mpg: [13.61, 0.54], throughput_vph: [1473, 30.02]}
# Fig. 4 and §Experiments: RL RVs at 5 % under perturbations from 1000 s to 2800 s (absolute times).
fig4:
  wu:              {stabilised_s: 640, speed_stabilising_mps: 4.88, speed_perturbed_mps: 3.35, std_perturbed_mps: 1.35}
  ours_efficiency: {stabilised_s: 595, speed_stabilising_mps: 4.37, speed_perturbed_mps: 3.95, std_perturbed_mps: 0.80}
  ours_safety:     {stabilised_s: 890, speed_stabilising_mps: 3.48, speed_perturbed_mps: 3.31, std_perturbed_mps: 0.70}
# Claims of the abstract and §Experiments about the RL rows of Table II.
claims:
  safety_ttc_threshold_s: 4.0           # "increases TTC above the critical 4 s threshold" at every penetration
  drac_reduction_vs_idm: 0.80           # "reducing DRAC by up to 80 %"
  throughput_gain_vs_idm: 0.49          # "improvements in throughput of up to 49 %"
  fuel_economy_rank: 2                  # "consistently maintaining the second-highest fuel economy"
# Fig. 1 and §Introduction: shares of accelerations within [-0.5, 0.5] m/s^2. The paper prints only their gap,
# "24 %"; the two shares are CARL's I-24 set and its IDM simulation as ../shared/reference/i24_motion.md ("sanity
# anchors") gives them (92.4 - 68.9 = 23.5 points), not numbers of the paper's LaTeX or of the original's code;
# §Congestion Classifier: the classifier's validation accuracy. Percent, as the paper prints them.
fig1: {real_share_pct: 68.9, idm_share_pct: 92.4, gap_pct_points: 24}   # gap: the paper's "24 %"
classifier: {validation_accuracy_pct: 95.5}
