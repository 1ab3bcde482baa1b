"""Behaviour trees (BehaviorTree.CPP v4 XML) compiled to the pose graph every backend checks; see docs/behaviour.md."""
