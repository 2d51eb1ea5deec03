"""Expression synthesis (issue 9): expression weights as data (``presets``), the operations on
them (``operations``: neutralize, transfer) and the photo re-rendered with a new expression
(``synthesize``).  No Qt."""
