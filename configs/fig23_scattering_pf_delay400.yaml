description: "Seed figure 23 (bottom): scattering PF in the scenario of fig23_pf_delay400 (400-sample delay, same operator and wall) stays bounded and settles in contact."
extends: fig23_pf_delay400.yaml
architecture:
  type: scattering_pf
  b: 25.0
