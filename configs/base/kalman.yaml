# The seed's constant-acceleration Kalman filter (seed §3) in the loop on both sides, steady-state form,
# tuned to the measurement noise of base/noisy.yaml: R = (0.1 mm)^2, q = 1e5 (bandwidth ~ (q/R)^(1/6)).
sensors:
  master:
    estimator: {type: kf_ss, q: 1.0e5, r: 1.0e-8}
  slave:
    estimator: {type: kf_ss, q: 1.0e5, r: 1.0e-8}
