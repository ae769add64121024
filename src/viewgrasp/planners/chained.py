"""One planner's views while it has any, then another's (ours).

``pca_across`` and ``fixed`` have four views to offer and then give up, which ends the episode
(``planner_gave_up``) while views are left under the view limit: with the previous default
detector, 278 of ``pca_across``'s 730 episodes on the unnamed YCB objects and 299 of ``fixed``'s
ended so. A chain keeps the first planner's views, which find most of the holding grasps
early, and goes on with the second's where the first has nothing left: ``pca_across``
or ``fixed`` then ``grasp_driven``, which looks at the unknown space the detector's leading
candidates still need (``pca_across_driven`` and ``fixed_driven`` in the registry; ``fixed``
then ``random``, ``fixed_random``, is the control: more views, not chosen for the grasps; a
chain may be a chain's first part: ``fixed_across_driven`` is ``fixed``, then ``pca_across``,
then ``grasp_driven``).

The first planner decides from every state until it gives up once; from then on the second
decides. The second's uncertain space (``wants_uncertain_space``) is computed only when it is
read (``ExplorationState.uncertain_space_world``), so the views the first planner decides do not
pay for it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from .base import ExplorationState, Planner, PlannerDecision


@dataclass
class ChainedPlanner:
    """``first``'s decisions until it gives up, then ``then``'s (module doc)."""

    first: Planner
    then: Planner
    name: str
    _switched_at_view: int | None = field(default=None, init=False, repr=False)

    @property
    def wants_uncertain_space(self) -> bool:
        wants = (getattr(p, "wants_uncertain_space", False) for p in (self.first, self.then))
        return any(wants)

    def next_view(self, state: ExplorationState) -> PlannerDecision:
        if self._switched_at_view is None:
            decision = self.first.next_view(state)
            if decision.T_world_cam is not None:
                return _tagged(decision, self.first.name)
            self._switched_at_view = state.view_index
        decision = self.then.next_view(state)
        tagged = _tagged(decision, self.then.name)
        tagged.info["switched_at_view"] = self._switched_at_view
        return tagged


def _tagged(decision: PlannerDecision, planner: str) -> PlannerDecision:
    """The decision with the deciding planner's name in its info (for the episode record); a
    chain inside a chain has named the planner of its own part already, which is kept."""
    return dataclasses.replace(decision, info={"decided_by": planner, **decision.info})
