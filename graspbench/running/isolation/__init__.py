"""Isolation: a policy's own code in a process apart from the simulation that judges it.

``modes`` decides where each policy of a run runs (in the worker, in a plain process of its
own, or in that process under the bubblewrap ``sandbox``); ``proxy`` is what a worker runs in
place of an isolated policy, ``host`` the process that alone imports and runs it, ``channel``
the wire between them and ``tree`` the process-tree handling that ends what a policy started.
"""
