# Not a real chip: 28-bit words, used to separate quantization error from discretisation error
# in studies (its quantization error is far below any physical chip's).
name: ideal-s28
kind: digital
description: wide 28-bit reference arithmetic (not a real chip)
arithmetic:
  state: s28.22
  coef: s28.24
  velocity: s28.28
  acc_bits: 62
  rounding: half_even
  overflow: saturate
  coef_rounding: half_even
  acc_overflow: saturate
memory: {state_words_per_pe: 64, template_words_per_pe: 64, line_buffer_words_per_pe: 64}
