# The paper's stop rule (Li et al.): accumulated plan |xte| below 0.1 m
rule: quality_below
threshold: 0.1          # m, accumulated |xte| over the H = 25 plan
