"""The C step's status values that its logs carry: ``enum fp_status`` of
controller_c/forgepath_controller.h, which tests/test_supervision.py reads to hold these equal."""

QP_FAILED = 1  # FP_QP_FAILED: the QP failed this step, the fallback's damped hold held the arm
STOPPING = 2  # FP_STOPPING: the protective stop (after failures_before_stop failures, or an event)
