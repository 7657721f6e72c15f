"""Review sessions in Rerun: paired frames, windows with labels, capture statistics."""

from saeda_collect.review.blueprint import review_blueprint
from saeda_collect.review.pairing import Pairing, pair_nearest
from saeda_collect.review.recording import log_review, write_review
from saeda_collect.review.source import ReviewItem, WindowView, open_review
from saeda_collect.review.viewer import ViewerError, check_viewer_can_start, spawn_review

__all__ = [
    "Pairing",
    "ReviewItem",
    "ViewerError",
    "WindowView",
    "check_viewer_can_start",
    "log_review",
    "open_review",
    "pair_nearest",
    "review_blueprint",
    "spawn_review",
    "write_review",
]
