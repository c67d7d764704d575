"""Evaluation: experiments, campaigns, reports."""
