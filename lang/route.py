"""Route instructions to tasks: ``python -m lang.route [OPTIONS] [INSTRUCTION ...]``.

Reads instructions from the arguments, or one per line from standard input, and prints one
line per instruction: the task name (or ``unknown``), a tab, the confidence (4 decimals: the
gate score, cosine similarity of the base encoder's embedding to the nearest train phrasing;
below the router's calibrated threshold the answer is ``unknown``). ``--details`` adds the
K-Means cluster's task and the cosine to its centroid. A blank input line prints
``unknown<TAB>0.0000`` so that output lines stay aligned with input lines; so does a line that
is not UTF-8 text, with a message on standard error naming it. Progress messages go to standard
error.

    echo "open the drawer" | python -m lang.route
    python -m lang.route --raw "turn on the green led" "make me a sandwich"
"""

from __future__ import annotations

import argparse
import sys

from lang.build import RouterSettings, get_router
from lang.encoders import DEFAULT_ENCODER, ENCODERS, EncoderError
from lang.instructions import TRAIN_PATH, InstructionSetError
from lang.router import UNKNOWN, Route


def read_lines(stream) -> list[str | None]:
    """Lines of a byte stream as text, without their line ends; a line that is not UTF-8 is None."""
    out: list[str | None] = []
    for raw in stream:
        try:
            out.append(raw.decode("utf-8").rstrip("\r\n"))
        except UnicodeDecodeError:
            out.append(None)
    return out


def _is_text(t: str) -> bool:
    """False for strings holding lone surrogates (undecodable bytes of an argument, as Python passes them)."""
    try:
        t.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lang.route", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("instructions", nargs="*", help="instructions to route (default: read stdin, one per line)")
    p.add_argument("--encoder", default=DEFAULT_ENCODER,
                   help=f"encoder name ({', '.join(sorted(ENCODERS))}) or a local sentence-transformers folder")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--finetuned", dest="finetune", action="store_true", default=True,
                   help="fine-tuned encoder (default)")
    g.add_argument("--raw", dest="finetune", action="store_false", help="the encoder as shipped, not fine-tuned")
    p.add_argument("--train", default=str(TRAIN_PATH), help="train instruction file the router is fitted on")
    p.add_argument("--cache-dir", default=None,
                   help="router cache (default $SEARCH_POLICY_CACHE or ~/.cache/search-policy)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rebuild", action="store_true", help="refit the router even if it is cached")
    p.add_argument("--details", action="store_true", help="also print the cluster's task and centroid cosine")
    a = p.parse_args(argv)

    try:
        router = get_router(a.encoder, a.finetune, instructions=a.train, settings=RouterSettings(seed=a.seed),
                            cache_dir=a.cache_dir, rebuild=a.rebuild)
    except (EncoderError, InstructionSetError, ValueError, ImportError) as exc:
        p.error(str(exc))
    lines = a.instructions if a.instructions else read_lines(sys.stdin.buffer)
    bad = [i for i, t in enumerate(lines) if t is not None and not _is_text(t)]
    lines = [None if i in bad else t for i, t in enumerate(lines)]
    for i in sorted(set(bad) | {i for i, t in enumerate(lines) if t is None}):
        print(f"error: {'argument' if a.instructions else 'line'} {i + 1} is not UTF-8 text; answered unknown "
              "(the other lines are routed)", file=sys.stderr)
    texts = [t for t in lines if t is not None and t.strip()]
    routed = iter(router.route_details(texts) if texts else [])
    for t in lines:
        r = next(routed) if t is not None and t.strip() else Route(UNKNOWN, 0.0, UNKNOWN, 0.0)
        extra = f"\t{r.cluster_task}\t{r.cluster_similarity:.4f}" if a.details else ""
        print(f"{r.task}\t{r.confidence:.4f}{extra}")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
