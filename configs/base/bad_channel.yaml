# A realistic channel: 10 samples of delay plus up to 8 of uniform jitter, packets may overtake each
# other, and 30 % of them are lost. Every architecture of the comparison in the README runs over it.
channel:
  delay: 10
  jitter: {type: uniform, max: 8}
  reorder: true
  loss: 0.3
