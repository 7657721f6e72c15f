"""Where an annotator should look: the segments of a session between suggested changes of
surface, their labels where a trained run gives them, and the windows to check first."""

from saeda_collect.suggestions.segments import Segment, Suggestions
from saeda_collect.suggestions.suggest import WindowPrediction, suggest

__all__ = ["Segment", "Suggestions", "WindowPrediction", "suggest"]
