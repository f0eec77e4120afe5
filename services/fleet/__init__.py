"""The fleet manager: task allocation and traffic for several robots in one hospital."""
