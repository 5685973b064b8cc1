openapi: 3.1.0
info:
  title: dvatune
  summary: Tune vibration absorbers on beams crossed by moving loads.
  version: '1'
paths:
  /livez:
    get:
      tags:
      - service
      summary: Livez
      description: 'Liveness: answers at once, whatever the workers and the store
        are doing.'
      operationId: livez
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
  /health:
    get:
      tags:
      - service
      summary: Health
      description: 'Readiness: the store answers within a timeout, the solver pool
        can take work, and every

        job worker is alive (a dead one is restarted at once). 503 with `checks` otherwise.'
      operationId: health
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema: {}
        '503':
          description: 'Not ready: `checks` says which part.'
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
  /v1/simulate:
    post:
      tags:
      - solver
      summary: Simulate Endpoint
      description: 'Simulate a scenario: peaks (value, time) of every quantity, histories
        if asked (at

        most `DVATUNE_MAX_SERIES_VALUES`; longer ones from ``POST /v1/simulate/series``).'
      operationId: simulate
      security:
      - HTTPBearer: []
      parameters:
      - name: samples
        in: query
        required: false
        schema:
          type: integer
          maximum: 100000
          minimum: 0
          description: Evenly spaced series samples.
          default: 0
          title: Samples
        description: Evenly spaced series samples.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/Scenario'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/SimulationResult'
        '401':
          description: Missing or wrong bearer token (when the service has one).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '500':
          description: Unexpected server error (no internals disclosed).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request body too large.
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: 'Invalid request: `errors` names every bad field as {loc, msg}.'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: 'Busy or briefly unable (a full or restarting solver pool):
            retry after `Retry-After` s.'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '504':
          description: The computation did not end within its time limit plus the
            grace, and was stopped.
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /v1/simulate/series:
    post:
      tags:
      - solver
      summary: Simulate Series Endpoint
      description: 'A scenario''s histories as CSV (``time``, ``midspan_deflection``,
        then

        ``subsystems[j].<quantity>``, ``stations[k].<quantity>`` and

        ``beam_absorbers[i].stroke``), streamed: the answer''s size does not weigh
        on the server

        (at most `DVATUNE_MAX_STREAMED_VALUES` values).'
      operationId: simulate_series
      security:
      - HTTPBearer: []
      parameters:
      - name: samples
        in: query
        required: true
        schema:
          type: integer
          maximum: 100000
          minimum: 2
          description: Evenly spaced series samples.
          title: Samples
        description: Evenly spaced series samples.
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/Scenario'
      responses:
        '200':
          description: 'The histories as CSV: a header row of column names, then one
            row per sample.'
          content:
            text/csv:
              schema:
                type: string
        '401':
          description: Missing or wrong bearer token (when the service has one).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '500':
          description: Unexpected server error (no internals disclosed).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request body too large.
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: 'Invalid request: `errors` names every bad field as {loc, msg}.'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: 'Busy or briefly unable (a full or restarting solver pool):
            retry after `Retry-After` s.'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '504':
          description: The computation did not end within its time limit plus the
            grace, and was stopped.
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /v1/optimize:
    post:
      tags:
      - optimiser
      summary: Optimize Endpoint
      description: 'Tune the absorber synchronously; `time_limit` (s) is capped, longer
        runs are jobs.


        The answer comes within `time_limit` plus the service''s `sync_grace` (its
        wait for a

        solver process included), or the call is stopped with a 504.'
      operationId: optimize
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/DesignProblem'
        required: true
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/DesignResult'
        '401':
          description: Missing or wrong bearer token (when the service has one).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '500':
          description: Unexpected server error (no internals disclosed).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request body too large.
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: 'Invalid request: `errors` names every bad field as {loc, msg}.'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: 'Busy or briefly unable (a full or restarting solver pool):
            retry after `Retry-After` s.'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '504':
          description: The computation did not end within its time limit plus the
            grace, and was stopped.
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      security:
      - HTTPBearer: []
  /v1/jobs:
    post:
      tags:
      - jobs
      summary: Submit Job
      description: 'Queue an optimisation; `Location` points to the job. The tenant''s
        limits apply: a

        `time_limit` or `max_evaluations` over them is a 422, a full queue a 429.'
      operationId: submit_job
      security:
      - HTTPBearer: []
      parameters:
      - name: idempotency-key
        in: header
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 200
          - type: 'null'
          description: 'Same key and body: the same job is returned.'
          title: Idempotency-Key
        description: 'Same key and body: the same job is returned.'
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/DesignProblem'
      responses:
        '202':
          description: Queued (or the job of the same idempotency key and body).
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobView'
          headers:
            Location:
              description: The job's URL, `/v1/jobs/{id}`.
              schema:
                type: string
        '401':
          description: Missing or wrong bearer token (when the service has one).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '500':
          description: Unexpected server error (no internals disclosed).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Idempotency key reused with another body.
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request body too large.
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: 'Invalid request: `errors` names every bad field as {loc, msg}.'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '429':
          description: 'The tenant has as many jobs queued or running as it may: retry
            after `Retry-After` s.'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: 'Busy or briefly unable (a full or restarting solver pool):
            retry after `Retry-After` s.'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
    get:
      tags:
      - jobs
      summary: List Jobs
      description: 'The caller''s tenant''s jobs in submission order, optionally of
        one state, a page at a

        time.'
      operationId: list_jobs
      security:
      - HTTPBearer: []
      parameters:
      - name: state
        in: query
        required: false
        schema:
          anyOf:
          - $ref: '#/components/schemas/JobState'
          - type: 'null'
          title: State
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 500
          minimum: 1
          default: 50
          title: Limit
      - name: cursor
        in: query
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          title: Cursor
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobPage'
        '401':
          description: Missing or wrong bearer token (when the service has one).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '500':
          description: Unexpected server error (no internals disclosed).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: 'Invalid request: `errors` names every bad field as {loc, msg}.'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: 'Busy or briefly unable (a full or restarting solver pool):
            retry after `Retry-After` s.'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /v1/jobs/{job_id}:
    get:
      tags:
      - jobs
      summary: Get Job
      description: 'A job of the caller''s tenant: state, progress (evaluations, best
        objective), result

        or error.'
      operationId: get_job
      security:
      - HTTPBearer: []
      parameters:
      - name: job_id
        in: path
        required: true
        schema:
          type: string
          title: Job Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobView'
        '401':
          description: Missing or wrong bearer token (when the service has one).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '500':
          description: Unexpected server error (no internals disclosed).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: No job with this id.
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: 'Busy or briefly unable (a full or restarting solver pool):
            retry after `Retry-After` s.'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
    delete:
      tags:
      - jobs
      summary: Cancel Job
      description: 'Cancel a queued or running job of the caller''s tenant; a finished
        job is left as it

        is.'
      operationId: cancel_job
      security:
      - HTTPBearer: []
      parameters:
      - name: job_id
        in: path
        required: true
        schema:
          type: string
          title: Job Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/JobView'
        '401':
          description: Missing or wrong bearer token (when the service has one).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '500':
          description: Unexpected server error (no internals disclosed).
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: No job with this id.
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: 'Busy or briefly unable (a full or restarting solver pool):
            retry after `Retry-After` s.'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
components:
  schemas:
    Absorber:
      properties:
        mass:
          type: number
          maximum: 1.0e+30
          exclusiveMinimum: 0.0
          title: Mass
          description: Absorber mass MA, kg.
        stiffness:
          type: number
          maximum: 1.0e+30
          exclusiveMinimum: 0.0
          title: Stiffness
          description: Absorber stiffness KA, N/m.
        damping:
          type: number
          maximum: 1.0e+30
          minimum: 0.0
          title: Damping
          description: Absorber damping CA, N s/m.
      additionalProperties: false
      type: object
      required:
      - mass
      - stiffness
      - damping
      title: Absorber
      description: Dynamic vibration absorber mounted on a subsystem.
    AbsorberResult:
      properties:
        stroke:
          $ref: '#/components/schemas/Peak'
          description: XA_i - X, m.
      additionalProperties: false
      type: object
      required:
      - stroke
      title: AbsorberResult
      description: The peak stroke of one of a subsystem's absorbers.
    AbsorberSeries:
      properties:
        stroke:
          items:
            type: number
          type: array
          title: Stroke
          description: XA_i - X, m.
      additionalProperties: false
      type: object
      required:
      - stroke
      title: AbsorberSeries
      description: Sampled stroke of one of a subsystem's absorbers.
    Axle:
      properties:
        offset:
          type: number
          maximum: 1.0e+30
          minimum: 0.0
          title: Offset
          description: Distance behind the train's first axle, m.
        mass:
          type: number
          maximum: 1.0e+30
          exclusiveMinimum: 0.0
          title: Mass
          description: Mass on the axle, kg.
      additionalProperties: false
      type: object
      required:
      - offset
      - mass
      title: Axle
      description: One axle of a train.
    Baselines:
      properties:
        no_absorber:
          type: number
          title: No Absorber
        den_hartog:
          type: number
          title: Den Hartog
          description: Den Hartog's tuning (undamped subsystem, harmonic force; damping
            ratio against the subsystem's frequency).
        warburton_h2:
          anyOf:
          - type: number
          - type: 'null'
          title: Warburton H2
          description: Warburton's H2 optimum (undamped subsystem, white-noise force;
            damping ratio against the absorber's frequency).
        nishihara_asami_hinf:
          anyOf:
          - type: number
          - type: 'null'
          title: Nishihara Asami Hinf
          description: Nishihara and Asami's exact H-infinity optimum (undamped subsystem,
            harmonic force; damping ratio against the absorber's frequency).
        damped_hinf:
          anyOf:
          - type: number
          - type: 'null'
          title: Damped Hinf
          description: The numerical H-infinity optimum of the subsystem as it is,
            damped (harmonic force on it).
      additionalProperties: false
      type: object
      required:
      - no_absorber
      - den_hartog
      title: Baselines
      description: 'Aggregated objective of the reference designs: a mapping by name.
        Each classical

        tuning (`optim.baselines`) has the optimum''s absorber mass; the three added
        in v1.1 are

        absent from results stored before them.'
    Beam:
      properties:
        length:
          type: number
          maximum: 1.0e+30
          exclusiveMinimum: 0.0
          title: Length
          description: Span l, m.
        youngs_modulus:
          type: number
          maximum: 1.0e+30
          exclusiveMinimum: 0.0
          title: Youngs Modulus
          description: Young's modulus E, Pa.
        second_moment_of_area:
          type: number
          maximum: 1.0e+30
          exclusiveMinimum: 0.0
          title: Second Moment Of Area
          description: Second moment of area I, m^4.
        cross_section_area:
          type: number
          maximum: 1.0e+30
          exclusiveMinimum: 0.0
          title: Cross Section Area
          description: Cross-section area A, m^2.
        density:
          type: number
          maximum: 1.0e+30
          exclusiveMinimum: 0.0
          title: Density
          description: Density rho, kg/m^3.
        damping_ratio:
          type: number
          exclusiveMaximum: 1.0
          minimum: 0.0
          title: Damping Ratio
          description: Modal damping ratio zeta, -.
          default: 0.0
        spans:
          anyOf:
          - items:
              type: number
              maximum: 1.0e+30
              exclusiveMinimum: 0.0
            type: array
            maxItems: 10
            minItems: 1
          - type: 'null'
          title: Spans
          description: 'Span lengths from the left end, m, over pinned intermediate
            supports; their sum is `length`. Default: one span.'
        supports:
          prefixItems:
          - type: string
            enum:
            - pinned
            - clamped
            - free
          - type: string
            enum:
            - pinned
            - clamped
            - free
          type: array
          maxItems: 2
          minItems: 2
          title: Supports
          description: 'Left and right end: pinned, clamped or free.'
          default:
          - pinned
          - pinned
      additionalProperties: false
      type: object
      required:
      - length
      - youngs_modulus
      - second_moment_of_area
      - cross_section_area
      - density
      title: Beam
      description: 'Uniform Euler-Bernoulli beam: one span or several continuous ones
        over pinned

        intermediate supports, each end pinned, clamped or free.'
    BeamAbsorber:
      properties:
        position:
          type: number
          title: Position
          description: Where along the beam, m.
        mass:
          type: number
          maximum: 1.0e+30
          exclusiveMinimum: 0.0
          title: Mass
          description: Absorber mass, kg.
        stiffness:
          type: number
          maximum: 1.0e+30
          exclusiveMinimum: 0.0
          title: Stiffness
          description: Absorber stiffness, N/m.
        damping:
          type: number
          maximum: 1.0e+30
          minimum: 0.0
          title: Damping
          description: Absorber damping, N s/m.
      additionalProperties: false
      type: object
      required:
      - position
      - mass
      - stiffness
      - damping
      title: BeamAbsorber
      description: 'Tuned mass damper on the beam itself: a mass on a spring and damper
        at `position`,

        coupled both ways by nature (its force acts on the beam whatever `coupling`
        says).'
    BeamAbsorberRef:
      properties:
        beam_absorber:
          type: integer
          minimum: 0.0
          title: Beam Absorber
          description: Index among the scenario's beam absorbers.
      additionalProperties: false
      type: object
      required:
      - beam_absorber
      title: BeamAbsorberRef
      description: 'Beam absorber `beam_absorber` of the scenarios (its position stays;
        the design gives

        its mass, stiffness and damping).'
    BeamAbsorberResult:
      properties:
        position:
          type: number
          title: Position
          description: Where along the beam, m.
        stroke:
          $ref: '#/components/schemas/Peak'
          description: Its mass's displacement less the beam's under it, m.
      additionalProperties: false
      type: object
      required:
      - position
      - stroke
      title: BeamAbsorberResult
      description: The peak stroke of one beam absorber.
    BeamAbsorberSeries:
      properties:
        stroke:
          items:
            type: number
          type: array
          title: Stroke
          description: m.
      additionalProperties: false
      type: object
      required:
      - stroke
      title: BeamAbsorberSeries
      description: Sampled stroke of one beam absorber.
    BeamResult:
      properties:
        natural_frequencies:
          items:
            type: number
          type: array
          title: Natural Frequencies
          description: Unloaded natural frequencies, Hz.
        midspan_deflection:
          $ref: '#/components/schemas/Peak'
          description: Deflection at `Beam.midspan` (the middle of the longest span),
            m.
        stations:
          items:
            $ref: '#/components/schemas/StationResult'
          type: array
          title: Stations
          description: Peaks at the scenario's stations, in their order.
      additionalProperties: false
      type: object
      required:
      - natural_frequencies
      - midspan_deflection
      title: BeamResult
      description: Results for the beam.
    Bounds:
      properties:
        mass:
          prefixItems:
          - type: number
            maximum: 1.0e+30
            minimum: 0.0
          - type: number
            maximum: 1.0e+30
            minimum: 0.0
          type: array
          maxItems: 2
          minItems: 2
          title: Mass
          description: Absorber mass MA bounds, kg (lo > 0).
        stiffness:
          prefixItems:
          - type: number
            maximum: 1.0e+30
            minimum: 0.0
          - type: number
            maximum: 1.0e+30
            minimum: 0.0
          type: array
          maxItems: 2
          minItems: 2
          title: Stiffness
          description: Absorber stiffness KA bounds, N/m (lo > 0).
        damping:
          prefixItems:
          - type: number
            maximum: 1.0e+30
            minimum: 0.0
          - type: number
            maximum: 1.0e+30
            minimum: 0.0
          type: array
          maxItems: 2
          minItems: 2
          title: Damping
          description: Absorber damping CA bounds, N s/m.
      additionalProperties: false
      type: object
      required:
      - mass
      - stiffness
      - damping
      title: Bounds
      description: Search box of the absorber parameters; searched in log scale.
    Coupling:
      type: string
      enum:
      - one_way
      - two_way
      title: Coupling
      description: Whether subsystems load the beam back.
    DesignProblem:
      properties:
        scenarios:
          items:
            $ref: '#/components/schemas/Scenario'
          type: array
          maxItems: 64
          minItems: 1
          title: Scenarios
        tune:
          anyOf:
          - items:
              oneOf:
              - $ref: '#/components/schemas/SubsystemAbsorberRef'
              - $ref: '#/components/schemas/BeamAbsorberRef'
            type: array
            maxItems: 8
            minItems: 1
          - type: 'null'
          title: Tune
          description: 'The absorbers tuned together, each `{subsystem, absorber}`
            or `{beam_absorber}` (null: the absorber of `subsystem`, v1). The others
            stay as given.'
        subsystem:
          type: integer
          minimum: 0.0
          title: Subsystem
          description: Index of the subsystem whose quantity is the objective (and,
            without `tune`, carrying the absorber).
          default: 0
        objective:
          oneOf:
          - type: string
            enum:
            - displacement
            - velocity
            - acceleration
            - relative_displacement
          - $ref: '#/components/schemas/StationObjective'
          title: Objective
          description: Peak quantity of `subsystem` to minimise, or a station's `{station,
            quantity}`.
          default: relative_displacement
        aggregate:
          type: string
          enum:
          - max
          - mean
          title: Aggregate
          description: 'Over scenarios: worst case (max) or mean of the peaks.'
          default: max
        bounds:
          oneOf:
          - $ref: '#/components/schemas/Bounds'
          - items:
              $ref: '#/components/schemas/Bounds'
            type: array
            maxItems: 8
          title: Bounds
          description: 'Search box: one shared by every tuned absorber, or one per
            `tune` item.'
        max_absorber_stroke:
          anyOf:
          - type: number
            exclusiveMinimum: 0.0
          - type: 'null'
          title: Max Absorber Stroke
          description: Upper limit of every tuned absorber's peak stroke, m.
        max_total_absorber_mass:
          anyOf:
          - type: number
            exclusiveMinimum: 0.0
          - type: 'null'
          title: Max Total Absorber Mass
          description: Upper limit of the tuned absorbers' mass in all, kg.
        max_station_acceleration:
          anyOf:
          - type: number
            exclusiveMinimum: 0.0
          - type: 'null'
          title: Max Station Acceleration
          description: Upper limit of the peak beam acceleration at every station,
            m/s^2.
        method:
          type: string
          enum:
          - auto
          - ipopt
          - optuna
          - slp
          - pareto
          title: Method
          default: auto
        seed:
          type: integer
          maximum: 4294967295.0
          minimum: 0.0
          title: Seed
          description: Seed of every random choice.
          default: 0
        max_evaluations:
          anyOf:
          - type: integer
            maximum: 10000000.0
            minimum: 1.0
          - type: 'null'
          title: Max Evaluations
          description: Budget of design evaluations.
        time_limit:
          type: number
          maximum: 86400.0
          exclusiveMinimum: 0.0
          title: Time Limit
          description: Wall-time budget, s.
          default: 60.0
        tolerances:
          anyOf:
          - $ref: '#/components/schemas/Tolerances'
          - type: 'null'
          description: 'Relative tolerances: the objective becomes the worst case
            over their box (and over the scenarios'' ranges), `DesignResult.worst_case`
            says where (one absorber of `subsystem`, v1).'
      additionalProperties: false
      type: object
      required:
      - scenarios
      - bounds
      title: DesignProblem
      description: 'Tune the absorber of one subsystem (or several absorbers, `tune`)
        over one or more

        scenarios.'
    DesignResult:
      properties:
        absorber:
          $ref: '#/components/schemas/Absorber'
          description: 'The tuned absorber (with `tune`: the first).'
        absorbers:
          items:
            $ref: '#/components/schemas/Absorber'
          type: array
          title: Absorbers
          description: Every tuned absorber, in `tune` order (empty in results stored
            before v1.1).
        objective:
          type: number
          title: Objective
          description: Full-accuracy aggregated objective of `absorber`.
        baselines:
          $ref: '#/components/schemas/Baselines'
        reduction:
          type: number
          title: Reduction
          description: 1 - objective / baselines.no_absorber.
        absorber_stroke:
          type: number
          title: Absorber Stroke
          description: Worst peak stroke over scenarios (and over the tuned absorbers),
            m.
        feasible:
          type: boolean
          title: Feasible
        scenarios:
          items:
            $ref: '#/components/schemas/ScenarioValue'
          type: array
          title: Scenarios
        front:
          anyOf:
          - items:
              $ref: '#/components/schemas/FrontPoint'
            type: array
          - type: 'null'
          title: Front
        model_check:
          anyOf:
          - $ref: '#/components/schemas/ModelCheck'
          - type: 'null'
          description: 'When a scenario uses linear_inertia or moving_force: the design
            and the bare subsystem under moving_mass (null when every scenario already
            uses it).'
        method:
          type: string
          enum:
          - auto
          - ipopt
          - optuna
          - slp
          - pareto
          title: Method
          description: The method that ran (it may differ from the asked).
        status:
          $ref: '#/components/schemas/Status'
        message:
          type: string
          title: Message
        evaluations:
          type: integer
          title: Evaluations
        wall_time:
          type: number
          title: Wall Time
          description: s.
        seed:
          type: integer
          title: Seed
        history:
          items:
            $ref: '#/components/schemas/HistoryPoint'
          type: array
          title: History
        worst_case:
          anyOf:
          - $ref: '#/components/schemas/WorstCase'
          - type: 'null'
          description: 'With ranges or tolerances: where the worst point lies.'
        detuning:
          items:
            $ref: '#/components/schemas/DetuningPoint'
          type: array
          title: Detuning
          description: 'The objective with the absorber''s, then the subsystem''s
            stiffness at 0.9, 0.95, 1.05 and 1.1 times its value: how sharp the optimum
            is (empty in results stored before v1.1, or when the time limit left no
            time for it).'
      additionalProperties: false
      type: object
      required:
      - absorber
      - objective
      - baselines
      - reduction
      - absorber_stroke
      - feasible
      - scenarios
      - method
      - status
      - message
      - evaluations
      - wall_time
      - seed
      - history
      title: DesignResult
      description: The tuned absorber and how good it is.
    DetuningPoint:
      properties:
        variable:
          type: string
          enum:
          - absorber_stiffness
          - subsystem_stiffness
          title: Variable
        factor:
          type: number
          title: Factor
          description: The stiffness's factor, -.
        objective:
          type: number
          title: Objective
          description: Aggregated objective, its unit.
      additionalProperties: false
      type: object
      required:
      - variable
      - factor
      - objective
      title: DetuningPoint
      description: The objective of the returned design with one stiffness scaled.
    Envelope:
      properties:
        variable:
          type: string
          title: Variable
          description: The ranged input, e.g. `loads[0].speed`.
        unit:
          type: string
          title: Unit
          description: 'Its unit: m/s, kg or m.'
        min:
          type: number
          title: Min
          description: Low end of the range, in the input's unit.
        max:
          type: number
          title: Max
          description: High end of the range.
        values:
          items:
            type: number
          type: array
          title: Values
          description: Where the peaks were computed, ascending.
        peaks:
          additionalProperties:
            items:
              type: number
            type: array
          type: object
          title: Peaks
          description: Per peak, named by its place in the result (`subsystems[0].acceleration`,
            `beam.midspan_deflection`, ...), its value at each of `values`.
        converged:
          type: boolean
          title: Converged
          description: Whether the search met its bound (no peak between the points
            computed can exceed a reported worst by more than `solver.envelope.ENVELOPE_RTOL`
            of it) within its evaluations.
      additionalProperties: false
      type: object
      required:
      - variable
      - unit
      - min
      - max
      - values
      - peaks
      - converged
      title: Envelope
      description: 'How every peak varies over a scenario''s range: the curve behind
        the worst values the

        result reports (each with `Peak.at`).'
    FrontPoint:
      properties:
        absorber:
          $ref: '#/components/schemas/Absorber'
          description: The (first tuned) absorber.
        objective:
          type: number
          title: Objective
        absorbers:
          anyOf:
          - items:
              $ref: '#/components/schemas/Absorber'
            type: array
          - type: 'null'
          title: Absorbers
          description: 'With several tuned absorbers: each, in `tune` order.'
        total_mass:
          anyOf:
          - type: number
          - type: 'null'
          title: Total Mass
          description: 'With several tuned absorbers: their mass in all, kg.'
      additionalProperties: false
      type: object
      required:
      - absorber
      - objective
      title: FrontPoint
      description: One design of the mass-objective Pareto front.
    Health:
      properties:
        status:
          type: string
          title: Status
          default: ok
        checks:
          anyOf:
          - additionalProperties:
              type: string
            type: object
          - type: 'null'
          title: Checks
          description: 'Readiness: per part (store, solver_pool, job_workers) ok or
            why not.'
      type: object
      title: Health
      description: 'Liveness (`/livez`), or readiness (`/health`): ``ok``, or ``unavailable``
        and why.'
    HistoryPoint:
      properties:
        evaluations:
          type: integer
          title: Evaluations
        objective:
          type: number
          title: Objective
      additionalProperties: false
      type: object
      required:
      - evaluations
      - objective
      title: HistoryPoint
      description: Best objective found after a number of evaluations.
    JobPage:
      properties:
        jobs:
          items:
            $ref: '#/components/schemas/JobView'
          type: array
          title: Jobs
        next_cursor:
          anyOf:
          - type: string
          - type: 'null'
          title: Next Cursor
          description: Pass as `cursor` for the next page.
      type: object
      required:
      - jobs
      - next_cursor
      title: JobPage
      description: A page of jobs in submission order.
    JobProgress:
      properties:
        evaluations:
          type: integer
          title: Evaluations
          description: Design evaluations so far.
        best:
          anyOf:
          - type: number
          - type: 'null'
          title: Best
          description: Best objective found so far, its unit.
      type: object
      required:
      - evaluations
      - best
      title: JobProgress
      description: How far a job has come.
    JobState:
      type: string
      enum:
      - queued
      - running
      - succeeded
      - failed
      - cancelled
      title: JobState
      description: Lifecycle of a job.
    JobView:
      properties:
        id:
          type: string
          title: Id
        state:
          $ref: '#/components/schemas/JobState'
        progress:
          $ref: '#/components/schemas/JobProgress'
        result:
          anyOf:
          - $ref: '#/components/schemas/DesignResult'
          - type: 'null'
          description: 'When succeeded, or cancelled while running: the best design
            found.'
        error:
          anyOf:
          - type: string
          - type: 'null'
          title: Error
          description: When failed.
        created_at:
          type: string
          format: date-time
          title: Created At
        updated_at:
          type: string
          format: date-time
          title: Updated At
      type: object
      required:
      - id
      - state
      - progress
      - result
      - error
      - created_at
      - updated_at
      title: JobView
      description: A job as the API shows it.
    LoadModel:
      type: string
      enum:
      - moving_force
      - linear_inertia
      - moving_mass
      title: LoadModel
      description: 'How a moving load acts on the beam: ``moving_mass`` is the complete
        model (the load''s

        full inertia, Coriolis and centripetal terms), the default; ``linear_inertia``
        is the

        paper''s approximation (the loads'' mass smeared over the span); ``moving_force``
        its

        weight alone.'
    ModalModel:
      properties:
        stations:
          items:
            type: number
          type: array
          maxItems: 2001
          minItems: 2
          title: Stations
          description: Positions along the beam, m, increasing from 0 to `beam.length`.
        frequencies:
          items:
            type: number
            maximum: 1.0e+30
            exclusiveMinimum: 0.0
          type: array
          maxItems: 500
          minItems: 1
          title: Frequencies
          description: Natural frequencies, Hz, ascending.
        modal_masses:
          items:
            type: number
            maximum: 1.0e+30
            exclusiveMinimum: 0.0
          type: array
          title: Modal Masses
          description: Modal masses (integral of rho A phi^2 for the given shapes),
            kg.
        damping_ratios:
          items:
            type: number
            exclusiveMaximum: 1.0
            minimum: 0.0
          type: array
          title: Damping Ratios
          description: Modal damping ratios, -.
        shapes:
          items:
            items:
              type: number
              maximum: 1.0e+30
              minimum: -1.0e+30
            type: array
          type: array
          title: Shapes
          description: Per mode, its deflection at each station, m per unit modal
            coordinate.
        slopes:
          anyOf:
          - items:
              items:
                type: number
                maximum: 1.0e+30
                minimum: -1.0e+30
              type: array
            type: array
          - type: 'null'
          title: Slopes
          description: 'Per mode, its slope at each station, rad per unit modal coordinate;
            default: the not-a-knot cubic spline''s through the shapes.'
      additionalProperties: false
      type: object
      required:
      - stations
      - frequencies
      - modal_masses
      - damping_ratios
      - shapes
      title: ModalModel
      description: 'Modes imported from a finite-element model: values (and optionally
        slopes) at stations

        along the load path; shapes between stations by cubic Hermite interpolation.'
    ModelCheck:
      properties:
        load_model:
          type: string
          const: moving_mass
          title: Load Model
          default: moving_mass
        objective:
          type: number
          title: Objective
          description: Aggregated objective of the design under it.
        no_absorber:
          type: number
          title: No Absorber
          description: Aggregated objective of the bare subsystem.
        difference:
          type: number
          title: Difference
          description: objective under the full model / objective as optimised - 1.
      additionalProperties: false
      type: object
      required:
      - objective
      - no_absorber
      - difference
      title: ModelCheck
      description: The returned design and the bare subsystem re-evaluated under the
        full load model.
    MovingLoad:
      properties:
        mass:
          oneOf:
          - type: number
            maximum: 1.0e+30
            exclusiveMinimum: 0.0
          - $ref: '#/components/schemas/Range'
          title: Mass
          description: Mass M, kg (or a range).
        speed:
          oneOf:
          - type: number
            maximum: 1.0e+30
            exclusiveMinimum: 0.0
          - $ref: '#/components/schemas/Range'
          title: Speed
          description: Speed v, m/s (or a range).
        entry_time:
          type: number
          maximum: 1.0e+30
          minimum: 0.0
          title: Entry Time
          description: Time the load enters at x = 0, s.
          default: 0.0
      additionalProperties: false
      type: object
      required:
      - mass
      - speed
      title: MovingLoad
      description: A load crossing the beam at constant speed, from x = 0 to x = l.
    Peak:
      properties:
        value:
          type: number
          title: Value
          description: max |x(t)| over the window, in the quantity's unit.
        time:
          type: number
          title: Time
          description: Time of the peak, s.
        at:
          anyOf:
          - type: number
          - type: 'null'
          title: At
          description: 'With a range: the ranged input''s value where this worst peak
            occurs, in its unit; absent otherwise.'
      additionalProperties: false
      type: object
      required:
      - value
      - time
      title: Peak
      description: Largest absolute value of a history and the time it occurs.
    Range:
      properties:
        min:
          type: number
          title: Min
        max:
          type: number
          title: Max
      additionalProperties: false
      type: object
      required:
      - min
      - max
      title: Range
      description: 'A closed interval of one input, ``min < max`` (in the input''s
        unit): `simulate`

        reports the envelope of every peak over it.'
    Scenario:
      properties:
        beam:
          $ref: '#/components/schemas/Beam'
        modal_model:
          anyOf:
          - $ref: '#/components/schemas/ModalModel'
          - type: 'null'
          description: Imported modes replacing the beam's analytic ones (the beam
            then gives the load path's `length`; its other fields are not used by
            the modes).
        loads:
          items:
            oneOf:
            - $ref: '#/components/schemas/MovingLoad'
            - $ref: '#/components/schemas/Train'
            - $ref: '#/components/schemas/TrainPreset'
            - $ref: '#/components/schemas/Trolley'
          type: array
          maxItems: 50
          minItems: 1
          title: Loads
          description: Point loads, trains of axles, named trains (HSLM-A1 ... A10)
            or crane trolleys; at most 200 axles in all.
        load_model:
          $ref: '#/components/schemas/LoadModel'
          description: 'moving_mass (default: the complete model), linear_inertia
            (the paper''s approximation) or moving_force.'
          default: moving_mass
        coupling:
          $ref: '#/components/schemas/Coupling'
          default: one_way
        subsystems:
          items:
            $ref: '#/components/schemas/Subsystem'
          type: array
          maxItems: 16
          title: Subsystems
          description: Subsystems on the beam or riding on loads; may be empty (the
            beam alone).
        stations:
          items:
            type: number
          type: array
          maxItems: 64
          title: Stations
          description: Points along the beam, m, where its deflection and acceleration
            peaks are reported.
        beam_absorbers:
          items:
            $ref: '#/components/schemas/BeamAbsorber'
          type: array
          maxItems: 16
          title: Beam Absorbers
          description: Tuned mass dampers on the beam; each reports its stroke (its
            mass's displacement less the beam's under it).
        duration:
          anyOf:
          - type: number
            maximum: 3600.0
            exclusiveMinimum: 0.0
          - type: 'null'
          title: Duration
          description: 'Simulated window from t = 0, s; default: until the last load
            has left.'
        modes:
          anyOf:
          - type: integer
            maximum: 500.0
            minimum: 1.0
          - type: string
            const: auto
          title: Modes
          description: 'Number of beam modes, or "auto": doubled from 10 until no
            reported peak changes by more than `modes_rtol`.'
          default: 20
        modes_rtol:
          type: number
          exclusiveMaximum: 1.0
          exclusiveMinimum: 0.0
          title: Modes Rtol
          description: 'With modes "auto": the largest relative change of a peak accepted,
            -.'
          default: 1.0e-06
        gravity:
          type: number
          maximum: 1.0e+30
          exclusiveMinimum: 0.0
          title: Gravity
          description: Gravitational acceleration g, m/s^2.
          default: 9.81
        static_correction:
          type: boolean
          title: Static Correction
          description: 'Add the static deflection of the modes left out at every point
            force (loads, mounts, beam absorbers): the residual flexibility, so that
            few modes give the converged deflections, relative displacements and strokes
            (accelerations stay the kept modes'').'
          default: false
      additionalProperties: false
      type: object
      required:
      - beam
      - loads
      title: Scenario
      description: 'One simulation: a beam, its loads and the subsystems on it.'
    ScenarioValue:
      properties:
        objective:
          type: number
          title: Objective
          description: Peak of the objective quantity, its unit.
        absorber_stroke:
          type: number
          title: Absorber Stroke
          description: Peak absorber stroke (the tuned ones' worst), m.
        station_acceleration:
          anyOf:
          - type: number
          - type: 'null'
          title: Station Acceleration
          description: 'With `max_station_acceleration`: the worst station''s peak
            acceleration, m/s^2.'
      additionalProperties: false
      type: object
      required:
      - objective
      - absorber_stroke
      title: ScenarioValue
      description: Full-accuracy values of the design on one scenario.
    Series:
      properties:
        time:
          items:
            type: number
          type: array
          title: Time
          description: Times, s.
        midspan_deflection:
          items:
            type: number
          type: array
          title: Midspan Deflection
          description: u at `Beam.midspan`, m.
        subsystems:
          items:
            $ref: '#/components/schemas/SubsystemSeries'
          type: array
          title: Subsystems
        stations:
          items:
            $ref: '#/components/schemas/StationSeries'
          type: array
          title: Stations
        beam_absorbers:
          items:
            $ref: '#/components/schemas/BeamAbsorberSeries'
          type: array
          title: Beam Absorbers
      additionalProperties: false
      type: object
      required:
      - time
      - midspan_deflection
      - subsystems
      title: Series
      description: Histories on `samples` evenly spaced times over the window.
    SimulationResult:
      properties:
        duration:
          type: number
          title: Duration
          description: Simulated window, s.
        beam:
          $ref: '#/components/schemas/BeamResult'
        subsystems:
          items:
            $ref: '#/components/schemas/SubsystemResult'
          type: array
          title: Subsystems
        beam_absorbers:
          items:
            $ref: '#/components/schemas/BeamAbsorberResult'
          type: array
          title: Beam Absorbers
          description: Per beam absorber, its peak stroke.
        series:
          anyOf:
          - $ref: '#/components/schemas/Series'
          - type: 'null'
        envelope:
          anyOf:
          - $ref: '#/components/schemas/Envelope'
          - type: 'null'
          description: 'With a range: the peaks along it; the peaks above are the
            worst.'
        solver:
          $ref: '#/components/schemas/SolverInfo'
      additionalProperties: false
      type: object
      required:
      - duration
      - beam
      - subsystems
      - solver
      title: SimulationResult
      description: Response of a scenario.
    SolverInfo:
      properties:
        method:
          type: string
          enum:
          - closed_form
          - collocation
          - time_integration
          title: Method
        modes:
          type: integer
          title: Modes
        wall_time:
          type: number
          title: Wall Time
          description: Wall time of the simulation, s.
        modes_change:
          anyOf:
          - type: number
          - type: 'null'
          title: Modes Change
          description: 'With modes "auto": the largest relative change of a peak at
            the last doubling of the modes (within `modes_rtol` unless the cap of
            modes was reached).'
      additionalProperties: false
      type: object
      required:
      - method
      - modes
      - wall_time
      title: SolverInfo
      description: Which path computed the result.
    StationObjective:
      properties:
        station:
          type: integer
          minimum: 0.0
          title: Station
          description: Index among the scenario's stations.
        quantity:
          type: string
          enum:
          - deflection
          - acceleration
          title: Quantity
      additionalProperties: false
      type: object
      required:
      - station
      - quantity
      title: StationObjective
      description: A beam quantity at one of the scenarios' stations.
    StationResult:
      properties:
        position:
          type: number
          title: Position
          description: Where along the beam, m.
        deflection:
          $ref: '#/components/schemas/Peak'
          description: Beam deflection u(x, t), m.
        acceleration:
          $ref: '#/components/schemas/Peak'
          description: Beam acceleration u_tt(x, t), m/s^2.
      additionalProperties: false
      type: object
      required:
      - position
      - deflection
      - acceleration
      title: StationResult
      description: The beam's peaks at one station.
    StationSeries:
      properties:
        deflection:
          items:
            type: number
          type: array
          title: Deflection
          description: u(x, t), m.
        acceleration:
          items:
            type: number
          type: array
          title: Acceleration
          description: u_tt(x, t), m/s^2.
      additionalProperties: false
      type: object
      required:
      - deflection
      - acceleration
      title: StationSeries
      description: Sampled histories of the beam at one station.
    Status:
      type: string
      enum:
      - converged
      - not_converged
      - budget_exhausted
      - infeasible
      - failed
      - no_benefit
      title: Status
      description: How an optimisation ended.
    Subsystem:
      properties:
        mass:
          type: number
          maximum: 1.0e+30
          exclusiveMinimum: 0.0
          title: Mass
          description: Subsystem mass M1, kg.
        stiffness:
          type: number
          maximum: 1.0e+30
          exclusiveMinimum: 0.0
          title: Stiffness
          description: Mount stiffness K1, N/m.
        damping:
          type: number
          maximum: 1.0e+30
          minimum: 0.0
          title: Damping
          description: Mount damping C1, N s/m.
        position:
          anyOf:
          - oneOf:
            - type: number
            - $ref: '#/components/schemas/Range'
          - type: 'null'
          title: Position
          description: Mount position along the beam, m (or a range).
        on_load:
          anyOf:
          - type: integer
          - type: 'null'
          title: On Load
          description: Index of the load the subsystem rides on.
        absorber:
          anyOf:
          - $ref: '#/components/schemas/Absorber'
          - type: 'null'
          description: Its absorber (the one-absorber spelling).
        absorbers:
          anyOf:
          - items:
              $ref: '#/components/schemas/Absorber'
            type: array
            maxItems: 8
          - type: 'null'
          title: Absorbers
          description: Several absorbers on the subsystem, each on its own spring
            and damper (give this or `absorber`; one item is the same as `absorber`).
      additionalProperties: false
      type: object
      required:
      - mass
      - stiffness
      - damping
      title: Subsystem
      description: Mass-spring-damper mounted on the beam at `position` or riding
        on load `on_load`.
    SubsystemAbsorberRef:
      properties:
        subsystem:
          type: integer
          minimum: 0.0
          title: Subsystem
          description: Index of the subsystem.
        absorber:
          type: integer
          minimum: 0.0
          title: Absorber
          description: Index among the subsystem's absorbers.
          default: 0
      additionalProperties: false
      type: object
      required:
      - subsystem
      title: SubsystemAbsorberRef
      description: 'Absorber `absorber` of subsystem `subsystem` (the next index past
        its absorbers adds

        one).'
    SubsystemPeaks:
      properties:
        displacement:
          $ref: '#/components/schemas/Peak'
          description: Absolute displacement X, m.
        velocity:
          $ref: '#/components/schemas/Peak'
          description: Absolute velocity X', m/s.
        acceleration:
          $ref: '#/components/schemas/Peak'
          description: Absolute acceleration X'', m/s^2.
        relative_displacement:
          $ref: '#/components/schemas/Peak'
          description: X - Y, m.
        absorber_stroke:
          anyOf:
          - $ref: '#/components/schemas/Peak'
          - type: 'null'
          description: XA - X, m; absent without absorber.
        beam_deflection:
          $ref: '#/components/schemas/Peak'
          description: Base motion Y, m.
      additionalProperties: false
      type: object
      required:
      - displacement
      - velocity
      - acceleration
      - relative_displacement
      - beam_deflection
      title: SubsystemPeaks
      description: Peaks of one subsystem's histories.
    SubsystemResult:
      properties:
        natural_frequencies:
          items:
            type: number
          type: array
          title: Natural Frequencies
          description: Rigid-base natural frequencies, Hz.
        damping_ratios:
          items:
            type: number
          type: array
          title: Damping Ratios
          description: Rigid-base modal damping ratios, -.
        peaks:
          $ref: '#/components/schemas/SubsystemPeaks'
        absorbers:
          items:
            $ref: '#/components/schemas/AbsorberResult'
          type: array
          title: Absorbers
          description: Each absorber's stroke, in order (`peaks.absorber_stroke` is
            the first's).
      additionalProperties: false
      type: object
      required:
      - natural_frequencies
      - damping_ratios
      - peaks
      title: SubsystemResult
      description: Results for one subsystem.
    SubsystemSeries:
      properties:
        displacement:
          items:
            type: number
          type: array
          title: Displacement
        velocity:
          items:
            type: number
          type: array
          title: Velocity
        acceleration:
          items:
            type: number
          type: array
          title: Acceleration
        relative_displacement:
          items:
            type: number
          type: array
          title: Relative Displacement
        absorber_stroke:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          title: Absorber Stroke
        beam_deflection:
          items:
            type: number
          type: array
          title: Beam Deflection
        absorbers:
          items:
            $ref: '#/components/schemas/AbsorberSeries'
          type: array
          title: Absorbers
          description: 'With several absorbers: each one''s stroke, in order (the
            first''s is `absorber_stroke`); empty with one or none.'
      additionalProperties: false
      type: object
      required:
      - displacement
      - velocity
      - acceleration
      - relative_displacement
      - beam_deflection
      title: SubsystemSeries
      description: Sampled histories of one subsystem.
    Tolerances:
      properties:
        stiffness:
          type: number
          exclusiveMaximum: 1.0
          minimum: 0.0
          title: Stiffness
          description: The absorber's stiffness, -.
          default: 0.0
        mass:
          type: number
          exclusiveMaximum: 1.0
          minimum: 0.0
          title: Mass
          description: The absorber's mass, -.
          default: 0.0
        damping:
          type: number
          exclusiveMaximum: 1.0
          minimum: 0.0
          title: Damping
          description: The absorber's damping, -.
          default: 0.0
        subsystem_stiffness:
          type: number
          exclusiveMaximum: 1.0
          minimum: 0.0
          title: Subsystem Stiffness
          description: The subsystem's stiffness, -.
          default: 0.0
        subsystem_mass:
          type: number
          exclusiveMaximum: 1.0
          minimum: 0.0
          title: Subsystem Mass
          description: The subsystem's mass, -.
          default: 0.0
      additionalProperties: false
      type: object
      title: Tolerances
      description: 'Relative tolerances of the built system: the objective is the
        worst case over the box

        of ``1 +- r`` on each (the absorber''s: the built absorber is the design times
        factors in

        the box).'
    Train:
      properties:
        axles:
          items:
            $ref: '#/components/schemas/Axle'
          type: array
          maxItems: 200
          minItems: 1
          title: Axles
        speed:
          oneOf:
          - type: number
            maximum: 1.0e+30
            exclusiveMinimum: 0.0
          - $ref: '#/components/schemas/Range'
          title: Speed
          description: Speed v, m/s (or a range).
        entry_time:
          type: number
          maximum: 1.0e+30
          minimum: 0.0
          title: Entry Time
          description: Time the first axle enters, s.
          default: 0.0
      additionalProperties: false
      type: object
      required:
      - axles
      - speed
      title: Train
      description: Axles at fixed distances moving together at one speed.
    TrainPreset:
      properties:
        preset:
          type: string
          enum:
          - HSLM-A1
          - HSLM-A2
          - HSLM-A3
          - HSLM-A4
          - HSLM-A5
          - HSLM-A6
          - HSLM-A7
          - HSLM-A8
          - HSLM-A9
          - HSLM-A10
          title: Preset
          description: HSLM-A1 ... HSLM-A10.
        speed:
          oneOf:
          - type: number
            maximum: 1.0e+30
            exclusiveMinimum: 0.0
          - $ref: '#/components/schemas/Range'
          title: Speed
          description: Speed v, m/s (or a range).
        entry_time:
          type: number
          maximum: 1.0e+30
          minimum: 0.0
          title: Entry Time
          description: Time the first axle enters, s.
          default: 0.0
      additionalProperties: false
      type: object
      required:
      - preset
      - speed
      title: TrainPreset
      description: 'A named train: HSLM-A1 ... HSLM-A10 of EN 1991-2 Annex E (point
        forces P; the axle

        masses are P / g).'
    Trolley:
      properties:
        wheelbase:
          type: number
          maximum: 1.0e+30
          exclusiveMinimum: 0.0
          title: Wheelbase
          description: Distance between the wheels, m.
        mass:
          oneOf:
          - type: number
            maximum: 1.0e+30
            exclusiveMinimum: 0.0
          - $ref: '#/components/schemas/Range'
          title: Mass
          description: Trolley mass with its payload, kg (or a range).
        speed:
          oneOf:
          - type: number
            maximum: 1.0e+30
            exclusiveMinimum: 0.0
          - $ref: '#/components/schemas/Range'
          title: Speed
          description: Speed v, m/s (or a range).
        entry_time:
          type: number
          maximum: 1.0e+30
          minimum: 0.0
          title: Entry Time
          description: Time the first wheel enters, s.
          default: 0.0
      additionalProperties: false
      type: object
      required:
      - wheelbase
      - mass
      - speed
      title: Trolley
      description: 'A two-wheel crane trolley: its mass on two wheels `wheelbase`
        apart, half on each.'
    WorstCase:
      properties:
        scenario:
          type: integer
          title: Scenario
          description: Index of the scenario the worst point is in.
        where:
          additionalProperties:
            type: number
          type: object
          title: Where
          description: 'The ranged inputs (`loads[0].speed`, ...) and tolerance factors
            (`subsystem_stiffness`: 1.15, ...) there.'
        objective:
          type: number
          title: Objective
          description: The objective there, its unit.
        points:
          type: integer
          title: Points
          description: Worst points the optimisers worked on (the active set).
        rounds:
          type: integer
          title: Rounds
          description: Optimisations run, one per growth of the set.
        converged:
          type: boolean
          title: Converged
          description: Whether the continuum's worst is within `optim.robust.ROBUST_RTOL`
            of the active set's.
      additionalProperties: false
      type: object
      required:
      - scenario
      - where
      - objective
      - points
      - rounds
      - converged
      title: WorstCase
      description: 'Where the worst point of the ranges and tolerances lies for the
        returned design, and

        how the search of it ended.'
    Problem:
      description: An RFC 9457 problem document.
      properties:
        type:
          default: about:blank
          description: URI identifying the problem type.
          title: Type
          type: string
        title:
          title: Title
          type: string
        status:
          title: Status
          type: integer
        detail:
          title: Detail
          type: string
        instance:
          description: The request path.
          title: Instance
          type: string
        errors:
          anyOf:
          - items:
              additionalProperties: true
              type: object
            type: array
          - type: 'null'
          default: null
          description: 'For 422: every bad field as {loc, msg}.'
          title: Errors
      required:
      - title
      - status
      - detail
      - instance
      title: Problem
      type: object
  securitySchemes:
    HTTPBearer:
      type: http
      description: '`Authorization: Bearer <token>`, when the service sets DVATUNE_API_TOKEN
        or DVATUNE_API_TOKENS; the token names the tenant whose jobs the request sees.'
      scheme: bearer
