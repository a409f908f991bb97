description: "Seed figure 17: the wave variables of the scattering PF in contact at 0.8 m (u_m vs u_s, v_s vs v_m, channel energy), 10-sample delay, wave-domain low-pass at 10 Hz."
extends: fig15_scattering_pf_contact_sine.yaml
sim:
  duration: 10.0
