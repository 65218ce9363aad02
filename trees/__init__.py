"""Behaviour-tree factories (the unfold loop, the fold sequences) and the policy leaves."""
