# Trains a new model version into the shared volume; the servers pick it up on their next
# reload (every PARGCN_RELOAD_INTERVAL seconds) after it is fully written and verified.
apiVersion: batch/v1
kind: Job
metadata:
  name: pargcn-train
spec:
  backoffLimit: 3
  template:
    spec:
      restartPolicy: OnFailure
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
      containers:
        - name: train
          image: pargcn:latest
          # --resume makes a restarted pod continue where the last epoch ended (and starts a
          # fresh run when the directory has none).
          args: ["train", "--resume", "--prior=lpsp", "--train=2000", "--valid=100",
                 "--epochs=40", "--out=/models/pargcn-d2/2", "--quiet"]
          resources:
            requests: {cpu: "2", memory: 2Gi}
          volumeMounts:
            - {name: models, mountPath: /models}
      volumes:
        - name: models
          persistentVolumeClaim: {claimName: pargcn-models}
