# "A-Reg" baseline: value_reg_coef * mean V(s)^2 added to the critic loss, nominal discount.
# The coefficient is not given in the paper; 1e-3 makes the penalty comparable to the value loss for |V| ~ 10.
defaults:
  - ppo_base
  - _self_
name: areg
class_name: parkour.algorithms:ARegPPO
value_reg_coef: 1.0e-3
