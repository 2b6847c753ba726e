"""Collocation transcription of getting-up tasks into NLPs solved with Ipopt (see issue 3).

For now this package holds the command-line interface; the builder arrives with the OCP work.
"""
