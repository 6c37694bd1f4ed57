# "Reverse" laboratory drive system of the paper: the driving motor and the
# electric brake exchange their locations while "all its parameters and
# excitations remain unchanged".  Modelled as the same mechanical line as
# `nominal` (extended below) with the motor torque acting over the element
# where the tool's acted and the retarding torque over the element where the
# motor's acted, so that the MR dampers now sit next to the power receiver.
# The named shaft segments are the same physical cross-sections; their
# descriptions say what they are next to in this layout.  Fig. 9 shows "the
# dynamic torques transmitted by the same shaft segments" as Fig. 5, with
# the captions "between the MR dampers (a), at the overload coupling (b)
# and in the vicinity of the driving motor (c)": (a) and (b) are the same
# shafts, and (c) is Fig. 5c's brake input shaft, which is next to the
# driving motor once motor and brake are exchanged.  The line (and so every
# identified value, docs/identification.md) is the nominal one: "all its
# parameters and excitations remain unchanged".
extends: nominal
name: reverse
layout: reverse
description: >-
  Laboratory drive system (reverse): motor and electric brake exchanged, the
  MR dampers next to the power receiver (working tool).
segment_descriptions:
  between_dampers: shaft between the two MR dampers, now next to the power receiver
  overload_coupling: shaft next to the overload coupling (keyed hub seat)
  brake_input: shaft at the input of the driving motor (the brake's old place)
# Mode feedback (docs/control.md section 9): the law chosen on this rig's
# tuning runs (other supply switch-on and tool-step phases than the scored
# run): eq. 9's command switched by the energy rate ("spectral"); beta 0.6,
# the deepest modulation that stays below passive with 5 ms extra delay on
# every tuning run (beta 1 is 0.3 points better without the delay, worse
# than passive with it).
control: {feedback_law: spectral, feedback_beta: 0.6}
