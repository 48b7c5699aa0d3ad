"""``gpcpid analyze``: the designed loop's Bode, Nyquist, sensitivity, disk-margin and step
responses (:mod:`gpcpid.analyze.responses`, data only), their figures
(:mod:`gpcpid.analyze.plots`) and the output directory (:mod:`gpcpid.analyze.write`)."""
