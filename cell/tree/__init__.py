"""Behaviour trees: BehaviorTree.CPP v4 XML loaded into py-trees behaviours, with typed ports."""
