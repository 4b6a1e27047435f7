"""Instruction sets shipped with the package (data only; read them through lang.instructions).

- ``train.json``: ``{task name: [phrasing, ...]}``, at least 10 phrasings per task. The only
  task text used to fine-tune the encoder, fit the K-Means router and calibrate its gate.
- ``test.json``: same format, at least 3 phrasings per task, disjoint from train after case and
  whitespace normalisation. Held out: used for reporting only, never to fit or tune anything.
- ``ood.json``: ``[sentence, ...]``, out-of-domain probes ("make me a sandwich"); used only to
  report how many unrelated instructions the router rejects.
- ``ood_train.json``: ``[sentence, ...]``, other unrelated sentences (some close to the desk's
  words: "turn on the television", "stack the plates in the cupboard"); train-side data that
  calibrates the unknown-instruction gate. Disjoint from ``ood.json``.

Task names are the 34 of ``sim/tasks.py`` (kept in sync by a test, not by an import).
"""
