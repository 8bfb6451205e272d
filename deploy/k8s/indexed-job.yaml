# phongrt as a Kubernetes Indexed Job: pod i renders shard i of N of the scenes baked into the image
# (deploy/Dockerfile) into a volume shared by all pods. Keep the N in --shard equal to `completions`,
# and --threads equal to the CPU limit (tests/cluster.rs checks both, and that the memory request
# covers phongrt's own memory estimate for the bundled scenes).
#
#   kubectl apply -f deploy/k8s/indexed-job.yaml
#   kubectl wait --for=condition=complete job/phongrt --timeout=1h
#
# A retried pod (crash, eviction, node loss) resumes its shard: --skip-existing skips every output that
# is complete and up to date. Exit code 2 (bad input) fails the whole Job at once: retrying cannot help.
apiVersion: batch/v1
kind: Job
metadata:
  name: phongrt
  labels:
    app.kubernetes.io/name: phongrt
spec:
  completionMode: Indexed
  completions: 3
  parallelism: 3
  backoffLimit: 6
  podFailurePolicy:
    rules:
      - action: FailJob
        onExitCodes:
          containerName: phongrt
          operator: In
          values: [2]
      - action: Ignore        # evicted or preempted: retry without counting against backoffLimit
        onPodConditions:
          - type: DisruptionTarget
  template:
    metadata:
      labels:
        app.kubernetes.io/name: phongrt
    spec:
      restartPolicy: Never
      securityContext:
        runAsUser: 65532
        runAsGroup: 65532
        fsGroup: 65532
      containers:
        - name: phongrt
          image: registry.example.com/phongrt:0.1.0
          # JOB_COMPLETION_INDEX (0..completions-1) is set in every pod by the Job controller. `exec`:
          # phongrt becomes PID 1 and gets the pod's SIGTERM itself (it stops within an image row).
          command: ["sh", "-c"]
          args:
            - >-
              exec phongrt batch /opt/phongrt/scenes -o /data/out --skip-existing
              --shard "${JOB_COMPLETION_INDEX}/3" --threads 2
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              cpu: "2"
              memory: 2Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: phongrt-data   # ReadWriteMany, shared by all pods
