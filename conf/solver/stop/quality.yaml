# Quality target: the expert's median accumulated plan |xte| on the training tracks
rule: quality_below
threshold: 0.21         # m (the expert's median)
