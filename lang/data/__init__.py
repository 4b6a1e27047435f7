"""Instruction sets shipped with the package (data only; read them through lang.instructions).

- ``train.json``: ``{task name: [phrasing, ...]}``, 28-33 phrasings per task (1019). The only
  task text used to fine-tune the encoder, fit the K-Means router and calibrate its gate.
- ``test.json``: same format, at least 3 phrasings per task, disjoint from train after case and
  whitespace normalisation. Held out: used for reporting only, never to fit or tune anything.
- ``ood.json``: ``[sentence, ...]``, out-of-domain probes ("make me a sandwich"); used only to
  report how many unrelated instructions the router rejects.
- ``ood_train.json``: 273 unrelated sentences that calibrate the unknown-instruction gate
  (train-side data): 40 plain strings of the first set (some close to the desk's words: "turn on
  the television", "stack the plates in the cupboard"), then ``{"text": sentence, "kind": kind}``
  objects of six kinds (household tasks, questions, chit-chat, near misses such as "open the
  window", gibberish, objects not on the desk), written apart from the train set. Disjoint from
  ``ood.json`` and ``ood_heldout.json``.
- ``test_independent.json``: a second test set, ``{task: [phrasing, ...]}``, 185 phrasings written
  by someone who saw only the task list and the task descriptions, never ``train.json`` (exact
  duplicates of train or test phrasings were then dropped). Reporting only.
- ``ood_heldout.json``: ``[{"text", "kind"}, ...]``, 201 unrelated sentences of the same six kinds,
  written apart from the calibration sentences, for the gate's false-accept rate on sentences it was not calibrated on.
  Reporting only.

Task names are the 34 of ``sim/tasks.py`` (kept in sync by a test, not by an import).
"""
