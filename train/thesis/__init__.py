"""What the thesis knows: `leaves` (conditions and actions over the simulator's dicts), `spaces`
(Tables 1 and 3), `rewards` (Tables 2 and 9), `arenas` (Experiment 1's overrides), `budgets`;
one module per experiment (`exp1`, `exp2`, `exp3`, sharing `rows`) and `report` (results folders).
"""
