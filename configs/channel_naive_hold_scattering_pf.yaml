description: "Issue 7: scattering PF over the bad channel with the naive receiver that re-uses the last wave when none arrived: the channel generates energy (E_channel < 0), which the default zero-wave receiver never does."
extends: channel_scattering_pf.yaml
architecture:
  naive_hold: true
  wave_filter_hz: null  # the wave-domain low-pass would hide the effect (it only removes wave energy)
