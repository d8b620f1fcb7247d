"""The session room: a protocol run as a page sequence, for a person or a simulated participant.

``manager`` plans and runs a session (``PAGE_SEQUENCE``, ``SessionRunner``); ``pages`` and
``rounds`` are its step kinds; ``contract`` the records and the ``Frontend`` that takes part
(``console`` for a person, ``simulate`` for ``haru simulate``); ``registration`` and
``counterbalance`` start a session; ``teaching`` runs the live learner's process; ``status``
says where a study stands.
"""
