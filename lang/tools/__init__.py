"""lang's tools: ``python -m lang.tools.report`` (the clustering report: silhouette / ARI / NMI, routing
on both test sets, the gate's rates, PCA plots) and ``python -m lang.tools.select`` (fine-tuning
settings compared by cross-validation on the train phrasings only). The library (instruction
sets, encoders, fine-tuning, the router and its gate) is ``lang``; ``python -m lang.route`` routes."""
