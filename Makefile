# seeklib: run the course, build the report, check its provenance, run the tests.
#
#   make course                  every notebook in the tutorial profile, then the report into build/report/
#   make smoke                   the same in the smoke profile (CI; under 10 minutes)
#   make report PROFILE=report   regenerate figures/ with every notebook in the report profile, then
#                                build/report/ and the committed report/README.md
#   make course PROFILE=report ONLY=03_ddpg_source_seeking   re-run one notebook alone
#   make report-only [PROFILE=P] rebuild the report from existing results without running any notebook
#   make check                   provenance check of the lessons whose results are committed (CI)
#   make check-full              provenance check of every lesson: lists everything still missing
#   make test                    the test suite

PYTHON ?= python
PROFILE ?= tutorial
ONLY ?=
TIMEOUT ?=

COURSE_ARGS = --profile $(PROFILE) $(if $(ONLY),--only $(ONLY)) $(if $(TIMEOUT),--timeout $(TIMEOUT))

.PHONY: course smoke report report-only readme check check-full test

course:
	$(PYTHON) -m seeklib.course $(COURSE_ARGS)

smoke:
	$(MAKE) course PROFILE=smoke

# The course runner builds the report after the notebooks; with PROFILE=report it also rewrites report/README.md.
report: course

report-only:
	$(PYTHON) -m seeklib.report build --profile $(PROFILE)

readme:
	$(PYTHON) -m seeklib.report readme

check:
	$(PYTHON) -m seeklib.report check --available

check-full:
	$(PYTHON) -m seeklib.report check

test:
	$(PYTHON) -m pytest -q
