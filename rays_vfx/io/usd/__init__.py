"""USD: the rays schemas (:mod:`.schemas`), which files a stage may read and opening it (:mod:`.folders`), optics and
shot settings read per time code (:mod:`.read`), cameras authored (:mod:`.author`)."""
