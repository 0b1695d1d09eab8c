"""The QP-resolved hybrid position/force controller: its tasks, limits and gains (CasADi), the QP,
the C step it compiles into (controller_c/), and its Python binding (controller.py)."""
