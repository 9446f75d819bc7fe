"""A valid params file to mutate: what `identify -o` and `tune -o` write for a simulated swing."""

import tomllib

__all__ = ["GOOD"]

#: What `identify -o` and `tune -o` write for sample_logs/swing.csv (a valid file to mutate).
GOOD = tomllib.loads("""
recommended = "model"

[identified]
sample_rate_hz = 100.0
reference = "encoder"
delay_s = 0.2141722233410811
delay_samples = 21
group_delay_s = 0.5009057681410486
group_delay_samples = 50
bandwidth_hz = 0.772400383619242
gyro_bias_dps = 0.5104850255466035
gyro_saturation_fraction = 0.0
quality = 0.5830210938070137
gyro_scale = 1.000032749274671
gyro_scale_low = 0.9980326837761216
gyro_scale_high = 1.0020328147732203
gyro_scale_correction = 1.0
correlation_delay_s = 0.5008520093283861
correlation_quality = 0.9927401819348827
gain = 0.9570715251547811
gyro_bias_source = "encoder"
gyro_rest_fraction = 0.0
gyro_sign_ok = true
gyro_unit_ratio = 0.9991640973354269
gyro_lag_s = 0.009451750617722266
time_domain_residual_deg = 0.05485661819068061
interval_level = 0.9
family_chosen_by = "held_out"
n_logs = 1
excited_band_hz = [0.1953125, 1.171875]

[identified.intervals]
delay_s = [0.20730947824304188, 0.23269643748417118]
window_s = [0.5505284060159376, 0.5964057731839324]
gyro_lag_s = [0.00834038558914819, nan]

[identified.model]
kind = "moving_average"
delay_s = 0.2141722233410811
window_s = 0.573467089599935
accel_s2 = 0.006695122968244852

[cf]
beta_rad_s = 8.325251251826801
delay_s = 0.47090576814104856
gyro_lag_s = 0.0
gyro_scale = 1.0

[model]
A1_deg2 = 0.026888553386701923
q_angle_deg2_per_s = 0.00020288380005394465
q_bias_dps2_per_s = 0.0010661533025973972
p0_bias_dps2 = 1.0
gyro_lag_s = 0.009451750617722266
gyro_scale = 1.0
at_bound = "A1_deg2 (lower)"
""")
