"""The paper as scalar compiled functions: plant, geometry, field, allocation, goal point,
control law, the CBF baseline's closed form, and the guarantees' conditions. No env index, no
array layouts: every function here takes numbers (and one env's obstacle table) and returns numbers.
"""
